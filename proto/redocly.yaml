# Lint configuration of proto/openapi.yaml (tests/js/openapi.test.mjs): Redocly's recommended rules.
# StatusEvent, ProgressEvent and LevelReadyEvent describe the `data:` of the SSE events, which
# OpenAPI 3.1 cannot attach to a text/event-stream response; the contract test validates against
# them, so they are not "unused".
extends:
  - recommended
rules:
  no-unused-components: off
