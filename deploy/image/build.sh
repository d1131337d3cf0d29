#!/usr/bin/env bash
# Builds the nudge container image without a registry: `cargo build
# --release`, a root filesystem holding only the binary, the shared
# libraries `ldd` lists and a few files under /etc, loaded with
# `docker import`. No shell in it; it runs as uid 65532 with entrypoint
# /nudge. Tags nudge:<version> and nudge:latest (or --tag T).
#
#   deploy/image/build.sh [--tag T] [--binary PATH] [--out DIR]
#
# --binary PATH uses an already-built nudge instead of building one;
# --out DIR keeps the root filesystem there (default: a temporary folder).
set -euo pipefail
cd "$(dirname "$0")/../.."

version=$(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -1)
tags=("nudge:${version}" "nudge:latest")
binary=""
out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --tag) tags=("$2"); shift 2 ;;
    --binary) binary="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;;
    *) echo "build.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done

if ! docker info >/dev/null 2>&1; then
  echo "build.sh: no Docker daemon answers (docker info failed)" >&2
  exit 1
fi
if [ -z "$binary" ]; then
  cargo build --release --bin nudge
  binary=target/release/nudge
fi
[ -x "$binary" ] || { echo "build.sh: $binary is not an executable" >&2; exit 1; }

cleanup=""
if [ -z "$out" ]; then
  out=$(mktemp -d /tmp/nudge-rootfs.XXXXXX)
  cleanup="$out"
fi
trap '[ -n "$cleanup" ] && rm -rf "$cleanup"' EXIT
rm -rf "$out"
mkdir -p "$out"/{etc,data,tmp}

# The binary and every shared library it loads, at the paths ldd names.
install -m 0755 "$binary" "$out/nudge"
ldd "$binary" | awk '{ for (i = 1; i <= NF; i++) if ($i ~ /^\//) print $i }' | sort -u |
  while read -r lib; do
    mkdir -p "$out$(dirname "$lib")"
    cp -L "$lib" "$out$lib"
  done

# Who runs it (uid 65532, no login, no shell) and how names resolve.
cat > "$out/etc/passwd" <<'PASSWD'
root:x:0:0:root:/nonexistent:/usr/sbin/nologin
nudge:x:65532:65532:nudge:/data:/usr/sbin/nologin
PASSWD
cat > "$out/etc/group" <<'GROUP'
root:x:0:
nudge:x:65532:
GROUP
echo 'hosts: files dns' > "$out/etc/nsswitch.conf"
chmod 1777 "$out/tmp"

# Owners inside the image: root for everything, the nudge user for /data.
tar --numeric-owner --owner=0 --group=0 -C "$out" --exclude=./data -cf "$out.tar" .
tar --numeric-owner --owner=65532 --group=65532 -C "$out" -rf "$out.tar" ./data
trap '[ -n "$cleanup" ] && rm -rf "$cleanup"; rm -f "$out.tar"' EXIT

docker import \
  --change 'USER 65532:65532' \
  --change 'WORKDIR /data' \
  --change 'ENTRYPOINT ["/nudge"]' \
  --change 'CMD ["--help"]' \
  --change 'EXPOSE 50051 50052 50053 9090' \
  --change "LABEL org.opencontainers.image.title=nudge org.opencontainers.image.version=${version}" \
  "$out.tar" "${tags[0]}" >/dev/null
for tag in "${tags[@]:1}"; do
  docker tag "${tags[0]}" "$tag"
done
echo "built ${tags[*]} ($(du -sh "$out" | cut -f1) root filesystem: /nudge and $(find "$out" -name '*.so*' | wc -l) shared libraries)"
