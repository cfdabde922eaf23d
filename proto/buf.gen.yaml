# TypeScript bindings for the web client (run from web/ by `npm run gen`;
# the output folder is relative to web/ and is not checked in).
version: v2
clean: true
plugins:
  - local: protoc-gen-es
    out: src/gen
    opt:
      - target=ts
