openapi: 3.1.0
info:
  title: pdemesh remeshing service
  version: 1.0.0
  license:
    name: UNLICENSED (private project)
    identifier: LicenseRef-pdemesh-private
  summary: Turns dense triangle meshes into semi-regular (subdivision-connectivity) meshes.
  description: |
    `pdemesh-server` accepts a model, validates it before accepting it, runs the remeshing
    pipeline in a separate worker process, and serves the levels 0..L as they finish.

    * Every error is an RFC 9457 `application/problem+json` object with a stable `code`
      (`Problem`); codes are never renamed.
    * A job id is 128 random bits (32 hex digits). With `--token-file`, every `/v1` request needs
      `Authorization: Bearer <token>` and a job is visible only to the token that created it; any
      other token gets the same 404 as for a missing job.
    * Requests with `Transfer-Encoding` are refused with 411 (`chunked_upload_refused`), requests
      with a `Content-Encoding` other than `identity` with 415 (`content_encoding_unsupported`),
      and bodies over 64 KiB on any route but the upload with 413 (`body_too_large`), all before
      the body is read.
    * Every request head is checked before anything else, on every route: a POST, PUT or PATCH
      without Content-Length gets 411 (`length_required`); two Content-Length headers 400
      (`duplicate_content_length`), Content-Length with Transfer-Encoding 400
      (`ambiguous_body_length`), a control character in a header value, raw or percent-encoded
      (CR, LF, NUL ...), a bare LF or a folded line 400 (`bad_header`), a malformed request line
      400 (`bad_request`); a request line over 8 KiB 414 (`uri_too_long`); a header line over
      8 KiB or a head over 64 KiB 431 (`header_too_large`), more than 100 header fields 431
      (`too_many_headers`); more than 16 Range parts 416 (`range_not_satisfiable`); a head not
      complete 10 s after its first byte 408 (`request_timeout`); an upload body still arriving
      10 s after its head, at less than `--min-upload-rate` bytes per second on average (default
      16 KiB/s), 408 (`upload_too_slow`); an idle keep-alive connection is closed after 5 s. A
      refused request's connection is closed after the answer.
    * CORS: origins given with `--cors-origin` get `Access-Control-Allow-Origin` (and `OPTIONS`
      preflight answers 204 with the allowed methods and headers); others get no CORS headers.
    * Finished jobs expire `--result-ttl` seconds after they end (`expires_at`); then 404.
servers:
  - url: http://127.0.0.1:8080
    description: default loopback address
security:
  - {}
  - bearerAuth: []
tags:
  - name: jobs
    description: Remeshing jobs, their levels, manifest and report.
  - name: operations
    description: Liveness, readiness and metrics.
paths:
  /v1/jobs:
    post:
      tags: [jobs]
      operationId: createJob
      summary: Upload a model and create a remeshing job
      description: |
        The body is the model itself. It is read by the same reader the job uses, in a separate
        process with limits, before the job is accepted; a model that cannot be read gets 4xx with
        the reader's code. A repeated request with the same `Idempotency-Key` (same token) returns
        the original job with 200; the same key with a different body or options gets 422
        `idempotency_key_reused`.
      parameters:
        - name: levels
          in: query
          description: Finest level L; level k has base_faces * 4^k faces.
          schema: {type: integer, minimum: 0, maximum: 8, default: 4}
        - name: base_faces
          in: query
          description: Target base-mesh faces; 0 = chosen from the input.
          schema:
            default: 0
            anyOf:
              - {type: integer, const: 0}
              - {type: integer, minimum: 4, maximum: 100000}
        - name: fit
          in: query
          description: 'surface = level points on the original surface (closest); pde = the paper''s PDE patches; normal = each new point on the original along the normal of its prediction from the level before (a normal mesh: one scalar per detail in the stream).'
          schema: {type: string, enum: [pde, surface, normal], default: surface}
        - name: format
          in: query
          description: 'File format of every level: glb (glTF binary, for viewers), obj or ply (vertex order kept, for tools and learning pipelines).'
          schema: {type: string, enum: [glb, obj, ply], default: glb}
        - name: compression
          in: query
          description: 'GLB encoding of every level: draco (KHR_draco_mesh_compression) or none. Only with format glb.'
          schema: {type: string, enum: [draco, none], default: draco}
        - name: quantization
          in: query
          description: Draco position bits (a grid of 2^bits - 1 steps over the largest bounding-box side); scans whose levels have near-coincident vertices need more than 16 to keep them apart for readers that weld by position. Only with format glb.
          schema: {type: integer, minimum: 1, maximum: 30, default: 16}
        - name: textures
          in: query
          description: "auto = the input's materials, textures and vertex colours baked into one texture set every level shares (when it has a texture, colours or more than one material); none = plain levels with a grey default material. Only with format glb."
          schema: {type: string, enum: [auto, none], default: auto}
        - name: texture_size
          in: query
          description: "Side of the baked textures, a power of two; 0 = chosen from the input's texture detail and faces. Only with format glb."
          schema:
            default: 0
            anyOf:
              - {type: integer, const: 0}
              - {type: integer, enum: [64, 128, 256, 512, 1024, 2048, 4096]}
        - name: tolerance
          in: query
          description: "Stop at the first level whose two-sided Hausdorff distance to the input is at most this percentage of the bounding-box diagonal (levels is then the most it writes); 0 = off. Decimal text such as 0.25 (no sign or exponent). The report's tolerance object says which level met it, or that none up to levels did."
          schema:
            default: 0
            anyOf:
              - {type: number, const: 0}
              - {type: number, minimum: 0.001, maximum: 100}
        - name: feature_angle
          in: query
          description: "Edges whose two faces' normals differ by more than this angle are sharp features: the base keeps their corners and follows their curves, so every level has vertices on the creases and none across them; 0 = off. Degrees, decimal text such as 60 (no sign or exponent). The report's decimation.features object says how many crease edges, curves and corners were found and kept."
          schema:
            default: 60
            anyOf:
              - {type: number, const: 0}
              - {type: number, minimum: 1, maximum: 180}
        - name: remove_handles
          in: query
          description: "Remove handles and tunnels whose short loop is under this percentage of the bounding-box diagonal before decimation (scan noise that keeps the base from getting small); 0 = off, the input's topology is kept. Percent, decimal text such as 1.5 (no sign or exponent). The report's handles object says how many were removed and the genus before and after."
          schema:
            default: 0
            anyOf:
              - {type: number, const: 0}
              - {type: number, minimum: 0.01, maximum: 25}
        - name: error_weight
          in: query
          description: "0 = the paper's shape-first collapse priority for the base; above 0 it mixes in the distance to the original (quadrics): closer coarse levels (0.9: level 1 about 30 % closer on scans) for a lower minimum triangle quality on some meshes. Decimal text from 0 to 1 such as 0.9 (no sign or exponent). The report's decimation.quadric_weight says the weight used."
          schema:
            default: 0
            type: number
            minimum: 0
            maximum: 1
        - name: Idempotency-Key
          in: header
          description: 1 to 200 visible ASCII characters; makes retrying an upload safe.
          schema: {type: string, maxLength: 200, pattern: '^[!-~]+$'}
      requestBody:
        required: true
        description: The model. A Content-Length is required; chunked bodies are refused.
        content:
          model/gltf-binary:
            schema: {type: string, format: binary}
          model/gltf+json:
            schema: {type: string, format: binary}
          application/octet-stream:
            schema: {type: string, format: binary}
            example: raw Draco (.drc), OBJ, PLY, OFF or STL bytes
      responses:
        '200':
          description: Replay of an earlier request with the same Idempotency-Key.
          headers:
            Location: {$ref: '#/components/headers/Location'}
            Idempotent-Replayed:
              description: Always "true".
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '202':
          description: Accepted and queued.
          headers:
            Location: {$ref: '#/components/headers/Location'}
            Retry-After:
              description: Seconds to wait before the first poll.
              schema: {type: integer, minimum: 1}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '400':
          description: 'A bad query parameter or header: invalid_levels, invalid_base_faces, invalid_fit, invalid_format, invalid_compression, invalid_quantization, invalid_textures, invalid_texture_size, invalid_tolerance, invalid_feature_angle, invalid_remove_handles, invalid_error_weight, unknown_parameter, duplicate_parameter, option_not_applicable (a glb-only option with another format), invalid_idempotency_key, bad_content_length, duplicate_content_length, ambiguous_body_length (Content-Length with Transfer-Encoding), bad_header (a control character in a header value, raw or percent-encoded), bad_request, upload_incomplete. The options, their defaults and ranges are also served by GET /v1/options.'
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '411':
          description: 'No Content-Length (length_required) or a Transfer-Encoding (chunked_upload_refused).'
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '431':
          description: 'A header line over 8 KiB or a request head over 64 KiB (header_too_large), or more than 100 header fields (too_many_headers); answered before the body is read.'
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '413':
          description: 'The upload is larger than --max-upload-bytes (upload_too_large, with `limit`), answered from the headers before the body is read; or the model exceeds a reader limit.'
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '415':
          description: 'A Content-Type other than the three accepted (unsupported_media_type), a Content-Encoding (content_encoding_unsupported), or bytes of no known mesh format (unknown_format and other reader codes about the format).'
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '422':
          description: 'The model cannot be read: the reader''s own code (e.g. gltf_bad_magic, gltf_external_uri_denied, empty_input, non_finite_position, position_out_of_range for a vertex coordinate beyond +-1e38, index_out_of_range), model_reader_crashed, model_read_timeout, model_has_no_triangles, or idempotency_key_reused. `issues` lists what was found.'
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '500': {$ref: '#/components/responses/InternalError'}
        '503':
          description: 'The queue is full (queue_full); or the server is already reading and validating as many uploads over 256 KiB as it has cores (`--max-active-uploads`), answered before the body is read (server_busy); or in cluster mode the job store (Redis) is unreachable and nothing was accepted (store_unavailable); all with `retry_after`.'
          headers:
            Retry-After:
              description: Seconds after which a retry is likely to be accepted.
              schema: {type: integer, minimum: 1}
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '507':
          description: 'The data folder''s file system is full (insufficient_storage, with `retry_after`): answered from the headers when the upload would not fit with 1 MiB to spare, or when storing it ran out of space. A job that runs out of space while storing its results fails with the same code.'
          headers:
            Retry-After:
              description: Seconds after which a retry may find space again.
              schema: {type: integer, minimum: 1}
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
  /v1/jobs/{id}:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      tags: [jobs]
      operationId: getJob
      summary: A job's status, progress and (when done) its manifest
      responses:
        '200':
          description: The job.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
    delete:
      tags: [jobs]
      operationId: deleteJob
      summary: Cancel a queued or running job, or delete a finished one
      responses:
        '200':
          description: The job was queued or running and is now canceled (a running worker is stopped).
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '204':
          description: The finished job and its files were deleted.
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
  /v1/jobs/{id}/events:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      tags: [jobs]
      operationId: getJobEvents
      summary: Server-Sent Events of a job
      description: |
        Starts with `retry: 2000`, then the current state (a `status` event, one `level_ready` per
        level already finished), then live events. Event names and their `data` (JSON):
        `status` (StatusEvent), `progress` (ProgressEvent), `level_ready` (LevelReadyEvent), and
        exactly one final `done` (Job, when succeeded) or `error` (Problem, when failed, canceled,
        or the job disappeared), after which the server ends the stream. Comment lines
        (`: keep-alive`) are sent every few seconds while nothing happens. When the server shuts
        down the stream ends without a final event; reconnecting resumes from the current state.
        Each `level_ready` event has an `id`: the number of levels announced up to and including it.
        A reconnect with `Last-Event-ID` (EventSource sends it by itself) gets only the later
        levels; in cluster mode the ids are the same on every API node, so the stream may resume
        on another node.
      responses:
        '200':
          description: The event stream.
          content:
            text/event-stream:
              schema: {type: string}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
  /v1/jobs/{id}/manifest:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      tags: [jobs]
      operationId: getJobManifest
      summary: The levels of a job (the ones ready so far while it runs)
      responses:
        '200':
          description: The manifest; `complete` is true once the job has succeeded.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Manifest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
  /v1/jobs/{id}/levels/{level}:
    parameters:
      - $ref: '#/components/parameters/JobId'
      - name: level
        in: path
        required: true
        description: |
          Level k, 0 (the base mesh) to the job's `options.levels`, by number (`3`) or by file name
          (`level_3.glb`); or one of the job's texture files (`texture_base_color.jpg`, as the
          manifest's `textures` list them), which sit beside the levels so that a level's relative
          image URIs resolve here.
        schema:
          oneOf:
            - {type: integer, minimum: 0, maximum: 8}
            - {type: string, pattern: '^level_[0-9]+\.(glb|obj|ply)$'}
            - {type: string, pattern: '^texture_[a-z0-9_]{1,64}\.(png|jpg)$'}
    get:
      tags: [jobs]
      operationId: getJobLevel
      summary: One level in the job's format, or one of its texture files (immutable)
      description: |
        Available as soon as the level is ready (`level_ready`), also while the job runs; a job's
        textures are stored before its first level, so a level never names a texture that is not
        there yet. The bytes never change: a strong ETag, `If-None-Match` answers 304, and a single
        `Range` answers 206. The content type follows the job's `format`: model/gltf-binary (glb),
        model/obj (obj), application/octet-stream (ply); textures are image/png or image/jpeg.
      parameters:
        - name: If-None-Match
          in: header
          schema: {type: string}
        - name: Range
          in: header
          description: A single byte range, e.g. bytes=0-1023.
          schema: {type: string}
      responses:
        '200':
          description: The level or the texture.
          headers:
            ETag: {$ref: '#/components/headers/ETag'}
            Accept-Ranges:
              description: Always "bytes".
              schema: {type: string}
            Cache-Control:
              description: 'public (private with tokens), max-age=31536000, immutable.'
              schema: {type: string}
          content:
            model/gltf-binary:
              schema: {type: string, format: binary}
            model/obj:
              schema: {type: string, format: binary}
            application/octet-stream:
              schema: {type: string, format: binary}
            image/png:
              schema: {type: string, format: binary}
            image/jpeg:
              schema: {type: string, format: binary}
        '206':
          description: The requested byte range.
          headers:
            ETag: {$ref: '#/components/headers/ETag'}
            Content-Range:
              description: bytes FIRST-LAST/SIZE
              schema: {type: string}
          content:
            model/gltf-binary:
              schema: {type: string, format: binary}
            model/obj:
              schema: {type: string, format: binary}
            application/octet-stream:
              schema: {type: string, format: binary}
            image/png:
              schema: {type: string, format: binary}
            image/jpeg:
              schema: {type: string, format: binary}
        '304':
          description: Not modified (If-None-Match matched the ETag).
          headers:
            ETag: {$ref: '#/components/headers/ETag'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404':
          description: 'job_not_found, level_not_found (k outside 0..levels, or a name that is neither a level nor a texture file), level_not_ready (still being computed), level_not_available (the job ended without it), or texture_not_found (a texture file name the job does not list, or not while the job is queued, failed or canceled).'
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '416':
          description: 'range_not_satisfiable (outside the file, or several ranges).'
          headers:
            Content-Range:
              description: bytes */SIZE
              schema: {type: string}
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
  /v1/jobs/{id}/stream:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      tags: [jobs]
      operationId: getJobStream
      summary: The progressive stream of all levels (immutable)
      description: |
        The base mesh, then each level as details over the one before (format: proto/stream_format.md):
        any prefix up to a level's `stream_end` (manifest) decodes to that level, so a viewer can
        refine as the bytes arrive. Written with the whole result: 404 stream_not_ready until the job
        has succeeded. A strong ETag, `If-None-Match` answers 304, and a single `Range` answers 206.
      parameters:
        - name: If-None-Match
          in: header
          schema: {type: string}
        - name: Range
          in: header
          description: A single byte range, e.g. bytes=0-1023.
          schema: {type: string}
      responses:
        '200':
          description: The stream.
          headers:
            ETag: {$ref: '#/components/headers/ETag'}
            Cache-Control:
              description: 'public (private with tokens), max-age=31536000, immutable.'
              schema: {type: string}
          content:
            application/vnd.pdemesh.stream:
              schema: {type: string, format: binary}
        '206':
          description: The requested byte range.
          headers:
            ETag: {$ref: '#/components/headers/ETag'}
            Content-Range:
              description: bytes FIRST-LAST/SIZE
              schema: {type: string}
          content:
            application/vnd.pdemesh.stream:
              schema: {type: string, format: binary}
        '304':
          description: Not modified (If-None-Match matched the ETag).
          headers:
            ETag: {$ref: '#/components/headers/ETag'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404':
          description: 'job_not_found, stream_not_ready (the job has not succeeded yet) or stream_not_available.'
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '416':
          description: 'range_not_satisfiable (outside the file, or several ranges).'
          headers:
            Content-Range:
              description: bytes */SIZE
              schema: {type: string}
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
  /v1/jobs/{id}/input:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      tags: [jobs]
      operationId: getJobInput
      summary: The uploaded model as stored (immutable)
      description: |
        The upload, byte for byte, kept until the job is deleted or expires: what the viewer's
        "original" view draws beside the levels. The content type is that of the format the reader
        found (`input.format`): model/gltf-binary (glb), model/gltf+json (gltf), model/obj (obj),
        model/stl (stl), application/octet-stream (drc, ply, off). A strong ETag, `If-None-Match`
        answers 304, and a single `Range` answers 206.
      parameters:
        - name: If-None-Match
          in: header
          schema: {type: string}
        - name: Range
          in: header
          description: A single byte range, e.g. bytes=0-1023.
          schema: {type: string}
      responses:
        '200':
          description: The upload.
          headers:
            ETag: {$ref: '#/components/headers/ETag'}
            Cache-Control:
              description: 'public (private with tokens), max-age=31536000, immutable.'
              schema: {type: string}
          content:
            model/gltf-binary:
              schema: {type: string, format: binary}
            model/gltf+json:
              schema: {type: string, format: binary}
            model/obj:
              schema: {type: string, format: binary}
            model/stl:
              schema: {type: string, format: binary}
            application/octet-stream:
              schema: {type: string, format: binary}
        '206':
          description: The requested byte range.
          headers:
            ETag: {$ref: '#/components/headers/ETag'}
            Content-Range:
              description: bytes FIRST-LAST/SIZE
              schema: {type: string}
          content:
            model/gltf-binary:
              schema: {type: string, format: binary}
            model/gltf+json:
              schema: {type: string, format: binary}
            model/obj:
              schema: {type: string, format: binary}
            model/stl:
              schema: {type: string, format: binary}
            application/octet-stream:
              schema: {type: string, format: binary}
        '304':
          description: Not modified (If-None-Match matched the ETag).
          headers:
            ETag: {$ref: '#/components/headers/ETag'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404':
          description: 'job_not_found, or input_not_available (the stored upload is gone).'
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
        '416':
          description: 'range_not_satisfiable (outside the file, or several ranges).'
          headers:
            Content-Range:
              description: bytes */SIZE
              schema: {type: string}
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
  /v1/jobs/{id}/report:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      tags: [jobs]
      operationId: getJobReport
      summary: The pipeline's report.json of a succeeded job
      responses:
        '200':
          description: The report (input and base-mesh statistics, stage times, per-level figures).
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Report'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404':
          description: 'job_not_found, or report_not_ready (the job has not succeeded).'
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
  /v1/options:
    get:
      tags: [jobs]
      operationId: getJobOptions
      summary: The job options, their defaults and ranges
      description: |
        The table the query parameters of createJob are derived from (as are the CLI's flags): a
        client or a form can build a valid upload from it.
      security: []
      responses:
        '413': {$ref: '#/components/responses/BodyRefused'}
        '200':
          description: The option table.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/OptionTable'}
  /healthz:
    get:
      tags: [operations]
      operationId: getHealth
      summary: Liveness
      security: []
      responses:
        '413': {$ref: '#/components/responses/BodyRefused'}
        '200':
          description: The server process answers.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Health'}
  /readyz:
    get:
      tags: [operations]
      operationId: getReady
      summary: Readiness (accepting uploads)
      security: []
      responses:
        '413': {$ref: '#/components/responses/BodyRefused'}
        '200':
          description: Uploads are accepted.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Ready'}
        '503':
          description: 'not_ready: the queue is full, the server is stopping, or (cluster mode) Redis is unreachable.'
          headers:
            Retry-After:
              description: Seconds after which the server is likely ready again.
              schema: {type: integer, minimum: 1}
          content:
            application/problem+json:
              schema: {$ref: '#/components/schemas/Problem'}
  /metrics:
    get:
      tags: [operations]
      operationId: getMetrics
      summary: Prometheus metrics
      description: |
        Text exposition format 0.0.4: pdemesh_jobs{status}, pdemesh_queue_depth,
        pdemesh_queue_capacity, pdemesh_uploads_in_progress, pdemesh_workers_busy,
        pdemesh_workers, pdemesh_jobs_created_total, pdemesh_uploads_rejected_total,
        pdemesh_worker_crashes_total, pdemesh_worker_timeouts_total, pdemesh_bytes_received_total,
        pdemesh_bytes_sent_total, pdemesh_stage_seconds{stage} (summary), pdemesh_job_run_seconds,
        pdemesh_job_pipeline_seconds (summaries), pdemesh_http_requests_total{code}.
      security: []
      responses:
        '413': {$ref: '#/components/responses/BodyRefused'}
        '200':
          description: The metrics.
          content:
            text/plain:
              schema: {type: string}
components:
  securitySchemes:
    bearerAuth:
      type: http
      scheme: bearer
      description: Tokens listed in the server's --token-file (only when it is given).
  parameters:
    JobId:
      name: id
      in: path
      required: true
      description: The job id (32 lowercase hex digits).
      schema: {type: string, pattern: '^[0-9a-f]{32}$'}
  headers:
    Location:
      description: The job's URL, /v1/jobs/{id}.
      schema: {type: string}
    ETag:
      description: Strong entity tag of the level's bytes.
      schema: {type: string}
  responses:
    Unauthorized:
      description: 'unauthorized: a token file is configured and the request has no valid bearer token.'
      headers:
        WWW-Authenticate:
          description: Bearer realm="pdemesh"
          schema: {type: string}
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    NotFound:
      description: 'job_not_found: no such job for this token (also: expired, deleted).'
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    BodyRefused:
      description: 'body_too_large: a request body over 64 KiB on a route that takes none (also 411 chunked_upload_refused for Transfer-Encoding).'
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    InternalError:
      description: 'internal_error, job_store_failed, validation_failed.'
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
  schemas:
    Problem:
      type: object
      description: RFC 9457 problem details with the stable `code`.
      additionalProperties: false
      required: [type, title, status, code, detail]
      properties:
        type:
          type: string
          description: urn:pdemesh:problem:<code>
          pattern: '^urn:pdemesh:problem:[a-z0-9_]+$'
        title: {type: string, description: 'The HTTP status text.'}
        status: {type: integer, minimum: 400, maximum: 599}
        code: {type: string, pattern: '^[a-z0-9_]+$', description: 'Stable machine-readable code.'}
        detail: {type: string, description: 'What is wrong, for people; never a path or a library message.'}
        instance: {type: string, description: 'The request path (or the job''s path).'}
        limit: {type: integer, minimum: 0, description: 'The limit in bytes (413).'}
        retry_after: {type: integer, minimum: 1, description: 'Seconds, as in Retry-After (503).'}
        issues:
          type: array
          description: What validation found (422).
          items: {type: string}
    JobOptions:
      type: object
      additionalProperties: false
      description: Every job option with the value the job runs with (given or default).
      required: [levels, base_faces, fit, format, compression, quantization, textures, texture_size, tolerance, feature_angle, remove_handles, error_weight]
      properties:
        levels: {type: integer, minimum: 0, maximum: 8}
        base_faces:
          anyOf:
            - {type: integer, const: 0}
            - {type: integer, minimum: 4, maximum: 100000}
        fit: {type: string, enum: [pde, surface, normal]}
        format: {type: string, enum: [glb, obj, ply]}
        compression: {type: string, enum: [draco, none]}
        quantization: {type: integer, minimum: 1, maximum: 30}
        textures: {type: string, enum: [auto, none]}
        texture_size:
          anyOf:
            - {type: integer, const: 0}
            - {type: integer, enum: [64, 128, 256, 512, 1024, 2048, 4096]}
        tolerance:
          anyOf:
            - {type: number, const: 0}
            - {type: number, minimum: 0.001, maximum: 100}
        feature_angle:
          anyOf:
            - {type: number, const: 0}
            - {type: number, minimum: 1, maximum: 180}
        remove_handles:
          anyOf:
            - {type: number, const: 0}
            - {type: number, minimum: 0.01, maximum: 25}
        error_weight: {type: number, minimum: 0, maximum: 1}
    OptionTable:
      type: object
      additionalProperties: false
      required: [options]
      properties:
        options:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [name, flag, type, default, unit, description, error_code, only_with_format]
            properties:
              name: {type: string, description: 'Query parameter and JSON key.'}
              flag: {type: string, description: 'The CLI flag (pdemesh remesh / submit).'}
              type: {type: string, enum: [integer, number, string]}
              default: {type: [number, string]}
              minimum: {type: number}
              maximum: {type: number}
              automatic: {type: [integer, 'null'], description: 'A value outside minimum..maximum that means chosen from the input.'}
              power_of_two: {type: boolean, description: 'Integer options: only powers of two in minimum..maximum are accepted.'}
              choices: {type: array, items: {type: string}}
              unit: {type: string}
              description: {type: string}
              error_code: {type: string, description: 'The problem code of a bad value.'}
              only_with_format: {type: [string, 'null']}
    Job:
      type: object
      additionalProperties: false
      required: [id, status, stage, progress, levels_ready, options, input, attempts, timings,
                 created_at, started_at, finished_at, expires_at, error, links]
      properties:
        id: {type: string, pattern: '^[0-9a-f]{32}$'}
        status: {type: string, enum: [queued, running, succeeded, failed, canceled]}
        stage:
          type: [string, 'null']
          description: The pipeline stage of the last progress report (e.g. decimate, layout, level_2), "done" when succeeded.
        progress: {type: number, minimum: 0, maximum: 100}
        levels_ready: {type: integer, minimum: 0}
        options: {$ref: '#/components/schemas/JobOptions'}
        input:
          type: object
          additionalProperties: false
          required: [bytes, sha256, format, vertices, faces]
          properties:
            bytes: {type: integer, minimum: 0}
            sha256: {type: string, pattern: '^[0-9a-f]{64}$'}
            format: {type: string, description: 'As detected by the reader (glb, gltf, drc, obj, ply, off, stl).'}
            vertices: {type: integer, minimum: 0, description: 'Raw vertices as read (before welding).'}
            faces: {type: integer, minimum: 1}
        attempts: {type: integer, minimum: 0, description: 'Worker runs started; a restart during a run re-runs it.'}
        timings:
          type: object
          additionalProperties: false
          required: [run_seconds, pipeline_seconds]
          properties:
            run_seconds: {type: number, minimum: 0, description: 'Wall time of the last worker process.'}
            pipeline_seconds: {type: number, minimum: 0, description: 'Time inside the pipeline in that process.'}
        created_at: {type: string, format: date-time}
        started_at: {type: [string, 'null'], format: date-time}
        finished_at: {type: [string, 'null'], format: date-time}
        expires_at: {type: [string, 'null'], format: date-time, description: 'When a finished job is deleted.'}
        error:
          description: Why the job failed or was canceled (null otherwise).
          oneOf:
            - {$ref: '#/components/schemas/Problem'}
            - {type: 'null'}
        links:
          type: object
          additionalProperties: false
          required: [self, events, manifest, report, input]
          properties:
            self: {type: string}
            events: {type: string}
            manifest: {type: string}
            report: {type: string}
            input: {type: string, description: '/v1/jobs/{id}/input: the upload as stored.'}
        manifest: {$ref: '#/components/schemas/Manifest'}
    ManifestLevel:
      type: object
      required: [level, url, vertices, faces, bytes]
      properties:
        level: {type: integer, minimum: 0}
        url: {type: string, description: '/v1/jobs/{id}/levels/{level}'}
        file: {type: string, pattern: '^level_[0-9]+\.(glb|obj|ply)$', description: 'File name in a downloaded OUTDIR (level_<k>.<format>).'}
        vertices: {type: integer, minimum: 0}
        faces: {type: integer, minimum: 0}
        bytes: {type: integer, minimum: 0}
        hausdorff_percent: {type: [number, 'null'], description: 'Two-sided Hausdorff distance, % of the bbox diagonal.'}
        rms_percent: {type: [number, 'null'], description: 'Two-sided RMS distance, % of the bbox diagonal.'}
        min_quality: {type: [number, 'null']}
        mean_quality: {type: [number, 'null']}
        stream_end: {type: [integer, 'null'], minimum: 1, description: 'Byte count of the job''s stream (/stream) at which this level is complete: a prefix that long decodes to it.'}
    ManifestStream:
      type: object
      additionalProperties: false
      required: [file, bytes, url]
      description: The progressive stream of all levels (format proto/stream_format.md).
      properties:
        file: {type: string, enum: [levels.pdms], description: 'File name in OUTDIR.'}
        bytes: {type: integer, minimum: 0}
        url: {type: string, description: '/v1/jobs/{id}/stream'}
    ManifestTexture:
      type: object
      additionalProperties: false
      required: [file, media_type, role, bytes, url]
      description: A texture file every level of the job refers to by relative URI (stored once per job).
      properties:
        file: {type: string, pattern: '^texture_[a-z0-9_]{1,64}\.(png|jpg)$', description: 'File name in OUTDIR and the levels'' image URI.'}
        media_type: {type: string, enum: [image/png, image/jpeg]}
        role: {type: string, description: 'base_color, orm (occlusion, roughness, metallic), emissive, normal_level_<k> (one per level).'}
        bytes: {type: integer, minimum: 0}
        url: {type: string, description: '/v1/jobs/{id}/levels/{file}: beside the levels.'}
    Manifest:
      type: object
      additionalProperties: false
      required: [job, status, complete, levels, textures]
      properties:
        job: {type: string, pattern: '^[0-9a-f]{32}$'}
        status: {type: string, enum: [queued, running, succeeded, failed, canceled]}
        complete: {type: boolean, description: 'True once the job succeeded (error figures present).'}
        levels:
          type: array
          items: {$ref: '#/components/schemas/ManifestLevel'}
        textures:
          type: array
          description: 'The job''s texture files (empty without baking); while it runs, the ones stored so far, which is all of them from its first level on.'
          items: {$ref: '#/components/schemas/ManifestTexture'}
        stream:
          description: 'The job''s progressive stream once it has succeeded; null before (or for a job stored without one).'
          oneOf:
            - {$ref: '#/components/schemas/ManifestStream'}
            - {type: 'null'}
    Report:
      type: object
      description: The pipeline's report.json, as `pdemesh remesh` writes it.
    Health:
      type: object
      additionalProperties: false
      required: [status, pid]
      properties:
        status: {type: string, const: ok}
        pid: {type: integer}
    Ready:
      type: object
      additionalProperties: false
      required: [status, queue_depth, queue_capacity]
      properties:
        status: {type: string, const: ready}
        queue_depth: {type: integer, minimum: 0}
        queue_capacity: {type: integer, minimum: 1}
    StatusEvent:
      type: object
      additionalProperties: false
      required: [id, status, stage, progress]
      properties:
        id: {type: string, pattern: '^[0-9a-f]{32}$'}
        status: {type: string, enum: [queued, running, succeeded, failed, canceled]}
        stage: {type: string}
        progress: {type: number, minimum: 0, maximum: 100}
    ProgressEvent:
      type: object
      additionalProperties: false
      required: [stage, percent]
      properties:
        stage: {type: string}
        percent: {type: number, minimum: 0, maximum: 100}
    LevelReadyEvent:
      type: object
      additionalProperties: false
      required: [level, url, file, bytes, vertices, faces]
      properties:
        level: {type: integer, minimum: 0}
        url: {type: string}
        file: {type: string, pattern: '^level_[0-9]+\.(glb|obj|ply)$', description: 'level_<k>.<format>: the format of the job.'}
        bytes: {type: integer, minimum: 0}
        vertices: {type: integer, minimum: 0}
        faces: {type: integer, minimum: 0}
