# A conventional multi-stage build, for machines that can pull images from
# a registry. UNTESTED HERE: the machines nudge is built and tested on have
# no registry, so this file has never been built; deploy/image/build.sh is
# what CI builds and tests (same layout: /nudge, uid 65532, no shell).
#
#   docker build -f deploy/image/Dockerfile -t nudge:latest .
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --bin nudge \
 && mkdir -p /rootfs/data /rootfs/tmp /rootfs/etc \
 && cp target/release/nudge /rootfs/nudge \
 && ldd target/release/nudge | awk '{ for (i = 1; i <= NF; i++) if ($i ~ /^\//) print $i }' | sort -u \
    | while read -r lib; do mkdir -p "/rootfs$(dirname "$lib")"; cp -L "$lib" "/rootfs$lib"; done \
 && printf 'root:x:0:0:root:/nonexistent:/usr/sbin/nologin\nnudge:x:65532:65532:nudge:/data:/usr/sbin/nologin\n' > /rootfs/etc/passwd \
 && printf 'root:x:0:\nnudge:x:65532:\n' > /rootfs/etc/group \
 && echo 'hosts: files dns' > /rootfs/etc/nsswitch.conf \
 && chmod 1777 /rootfs/tmp \
 && chown 65532:65532 /rootfs/data

FROM scratch
COPY --from=build /rootfs/ /
USER 65532:65532
WORKDIR /data
EXPOSE 50051 50052 50053 9090
ENTRYPOINT ["/nudge"]
CMD ["--help"]
