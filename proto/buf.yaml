# buf module: the wire schema in this folder. TypeScript bindings are
# generated from it with buf.gen.yaml (npm run gen).
version: v2
modules:
  - path: .
lint:
  use:
    - STANDARD
  except:
    # The schema lives at proto/trompe.proto, not proto/trompe/v1/.
    - PACKAGE_DIRECTORY_MATCH
breaking:
  use:
    - FILE
