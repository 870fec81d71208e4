# The LTLZero image: both binaries (`learner`, `actor`) and the paper's case files.
# Build from the workspace root:  docker build -f deploy/Dockerfile -t ltlzero .
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p learner -p actor

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --home-dir /data ltlzero \
 && mkdir -p /data && chown ltlzero /data
COPY --from=build /src/target/release/learner /usr/local/bin/learner
COPY --from=build /src/target/release/actor /usr/local/bin/actor
COPY --from=build /src/cases /opt/ltlzero/cases
USER 10001
WORKDIR /data
ENTRYPOINT ["learner"]
CMD ["--help"]
