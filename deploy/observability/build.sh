#!/usr/bin/env bash
# Builds the Prometheus image of the compose cluster's `observability`
# profile without a registry, the way deploy/image/build.sh builds nudge's:
# Debian's `prometheus` package binary, the shared libraries `ldd` lists,
# its web assets, and a user, loaded with `docker import`. It runs as
# nobody (uid 65534), storage in /prometheus; compose mounts
# prometheus.yml and rules.yml into /etc/prometheus. Tag
# nudge-prometheus:latest (or --tag T).
#
#   apt-get install prometheus        # once: the binary this packs
#   deploy/observability/build.sh [--tag T] [--binary PATH]
set -euo pipefail
cd "$(dirname "$0")"

tag="nudge-prometheus:latest"
binary=$(command -v prometheus || true)
while [ $# -gt 0 ]; do
  case "$1" in
    --tag) tag="$2"; shift 2 ;;
    --binary) binary="$2"; shift 2 ;;
    -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;;
    *) echo "build.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
[ -n "$binary" ] && [ -x "$binary" ] || {
  echo "build.sh: no prometheus binary (apt-get install prometheus, or --binary PATH)" >&2
  exit 1
}
docker info >/dev/null 2>&1 || { echo "build.sh: no Docker daemon answers (docker info failed)" >&2; exit 1; }

out=$(mktemp -d /tmp/nudge-prometheus-rootfs.XXXXXX)
trap 'rm -rf "$out" "$out.tar"' EXIT
mkdir -p "$out"/{bin,etc/prometheus,prometheus,tmp}
install -m 0755 "$binary" "$out/bin/prometheus"
ldd "$binary" 2>/dev/null | awk '{ for (i = 1; i <= NF; i++) if ($i ~ /^\//) print $i }' | sort -u |
  while read -r lib; do
    mkdir -p "$out$(dirname "$lib")"
    cp -L "$lib" "$out$lib"
  done
# The web UI's assets, where Debian's build looks for them.
if [ -d /usr/share/prometheus ]; then
  mkdir -p "$out/usr/share"
  cp -rL /usr/share/prometheus "$out/usr/share/"
fi
cat > "$out/etc/passwd" <<'PASSWD'
root:x:0:0:root:/nonexistent:/usr/sbin/nologin
nobody:x:65534:65534:nobody:/nonexistent:/usr/sbin/nologin
PASSWD
cat > "$out/etc/group" <<'GROUP'
root:x:0:
nogroup:x:65534:
GROUP
echo 'hosts: files dns' > "$out/etc/nsswitch.conf"
chmod 1777 "$out/tmp"
tar --numeric-owner --owner=0 --group=0 -C "$out" --exclude=./prometheus -cf "$out.tar" .
tar --numeric-owner --owner=65534 --group=65534 -C "$out" -rf "$out.tar" ./prometheus
version=$("$binary" --version 2>&1 | sed -n '1s/^prometheus, version \([^ ]*\).*/\1/p')
docker import \
  --change 'USER 65534:65534' \
  --change 'WORKDIR /prometheus' \
  --change 'ENTRYPOINT ["/bin/prometheus"]' \
  --change 'CMD ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/prometheus"]' \
  --change 'EXPOSE 9090' \
  --change "LABEL org.opencontainers.image.title=nudge-prometheus org.opencontainers.image.version=${version}" \
  "$out.tar" "$tag" >/dev/null
echo "built $tag (prometheus ${version})"
