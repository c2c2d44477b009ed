openapi: 3.0.3
info:
  title: BehAct gateway
  version: 0.1.0
  description: |
    Commands in plain language become jobs: the brain plans them into library behaviors,
    then each behavior runs as Observe (robot bridge) -> act (actor, or the simulator's
    expert) -> Execute (robot bridge). One job executes at a time per arm; others queue.
    With a token configured (`--token-file`, `--token` or BEHACT_API_TOKEN) every /v1 call needs
    `Authorization: Bearer <token>`; /healthz, /readyz and /metrics stay open. The gateway refuses
    to start on a non-loopback address without a token (unless `--insecure-no-token`).

    Before any handler, every request passes these checks, in this order:
    - `Host` must be a name the gateway serves (localhost, 127.0.0.1, [::1], the --listen address,
      and each `--allowed-host`): otherwise 421 `misdirected_request` (DNS rebinding). GET
      /healthz, /readyz and /metrics answer any Host (probes use the pod's address).
    - an `Origin` header must be the page's own origin (scheme + Host) or listed with
      `--cors-origin`: otherwise 403 `cross_origin_refused`. A listed origin gets
      Access-Control-Allow-Origin and its OPTIONS preflight is answered 204.
    - the bearer token on /v1 (when configured): otherwise 401 `unauthenticated`.
    - a request with a body must send `Content-Type: application/json`: otherwise 415
      `unsupported_media_type` (an HTML form or a "simple" cross-site fetch cannot).

    Job states. Terminal: `succeeded` = every step executed AND verified (the simulator's success
    check says the task is done; for a dry run: planned); `executed` = every step executed but not
    verified (no sim configured, or the check call failed: `check.error` says why); `failed` = a
    step failed, the command was refused, or every step executed and the check says the task is not
    done (error code `verification_failed`, the check's reason in `check`); `cancelled`. A step's
    `succeeded` means executed (the bridge reached the pose); steps that never ran in a terminal job
    are `skipped`.
    Request bodies are limited to 64 KB. Errors are always `{"error": {"code", "message"}}`.

    Transport limits, on every route (gateway/README.md, "HTTP server"): more than 100 headers or
    16 KiB of request line and headers -> 431 `request_header_fields_too_large`; a body over the
    limit -> 413 `payload_too_large`; a target over 8 KiB -> 414 `uri_too_long`; a request not
    complete 10 s after its first byte -> 408 `request_timeout` and the connection closes; more
    than 50 requests/s (bursts of 100) from one address -> 429 `rate_limited` with Retry-After
    (/healthz and /readyz exempt); the worker queue full -> 503 `unavailable` with Retry-After; a
    method a path does not serve -> 405 `method_not_allowed` with Allow. Requests pipelined on one
    connection are answered in order.
servers:
  - url: http://127.0.0.1:8080
security:
  - bearer: []
paths:
  /v1/commands:
    post:
      summary: Queue a command job
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [text]
              properties:
                text: {type: string, minLength: 1, maxLength: 4096, example: put the poker in the box}
                dry_run: {type: boolean, default: false, description: plan only; steps are "skipped"}
                action_source:
                  type: string
                  enum: [actor, expert]
                  description: overrides the gateway's --action-source for this job
                conditioning:
                  type: string
                  enum: [behavior, command]
                  default: behavior
                  description: |
                    `behavior`: the brain decomposes the text into library behaviors, one step each.
                    `command`: the brain is bypassed (no decomposition, as the PerAct-style and
                    C2FARM-style baselines are run): the job runs `steps` steps, each Observe ->
                    actor Predict with the text itself as the instruction -> Execute; every step's
                    `behavior` is the text. Needs the actor action source.
                steps:
                  type: integer
                  minimum: 1
                  maximum: 32
                  description: 'required with `"conditioning": "command"` (and only allowed with it)'
                cell:
                  type: string
                  minLength: 1
                  maxLength: 64
                  description: >
                    the cell (arm) to run on, by its name in GET /v1/cells; absent: the first free
                    cell takes the job
                supervised:
                  type: boolean
                  default: false
                  description: >
                    before each step's motion the job waits in `awaiting_operator` with the actor's
                    proposal until the operator decides (POST .../steps/{n}/decision); actor source
                    only (400 naming 'supervised' with the expert)
      responses:
        '202':
          description: Queued
          headers:
            Location: {schema: {type: string}, description: '/v1/commands/{id}'}
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: string, example: cmd_5f423c36ddee9b51}
                  status: {type: string, example: queued}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404':
          description: No cell has the name in `cell` (the message names it and lists the cells)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '409':
          description: The cell named in `cell` is busy (a job holds it or waits for it)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '403': {$ref: '#/components/responses/CrossOrigin'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '421': {$ref: '#/components/responses/MisdirectedRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '503': {$ref: '#/components/responses/Unavailable'}
    get:
      summary: Recent jobs, newest first
      parameters:
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 500, default: 20}}
      responses:
        '200':
          description: Jobs
          content:
            application/json:
              schema:
                type: object
                properties:
                  commands: {type: array, items: {$ref: '#/components/schemas/Job'}}
        '401': {$ref: '#/components/responses/Unauthorized'}
  /v1/commands/{id}:
    get:
      summary: One job with its plan and steps
      parameters: [{$ref: '#/components/parameters/Id'}]
      responses:
        '200':
          description: The job
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
  /v1/commands/{id}/events:
    get:
      summary: Server-sent events, one per change of the job, until it ends
      description: |
        Each change is `id: <version>`, `event: job`, `data: <Job JSON>`; a final
        `event: end` with `data: {"status": ...}` closes the stream. Comments
        (`: keepalive`) are sent about once a second while nothing changes.
      parameters: [{$ref: '#/components/parameters/Id'}]
      responses:
        '200':
          description: The event stream
          content:
            text/event-stream:
              schema: {type: string}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
  /v1/commands/{id}/cancel:
    post:
      summary: Cancel a queued or running job (a running one stops the arm)
      parameters: [{$ref: '#/components/parameters/Id'}]
      responses:
        '202':
          description: Cancelled (queued) or cancelling (running); the job as it is now
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '409':
          description: The job already ended
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
  /v1/commands/{id}/interrupt:
    post:
      summary: Supervise a running (or queued) actor job from its next step on; the motion in progress finishes
      parameters: [{$ref: '#/components/parameters/Id'}]
      responses:
        '202':
          description: Taken; the job as it is now (`supervised` turns true when its next step starts)
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Job'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '409':
          description: The job already ended, or takes the expert's actions
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
  /v1/commands/{id}/steps/{n}/decision:
    post:
      summary: The operator's decision on the pending step of a supervised job
      description: >
        Any gateway of a fleet takes it: it is stored and judged by the gateway running the job (at
        once when that is this one, else within its lease poll interval); the answer waits for the
        verdict for up to max(2 s, 8 poll intervals).
      parameters:
        - {$ref: '#/components/parameters/Id'}
        - {name: n, in: path, required: true, schema: {type: integer, minimum: 1}, description: the pending step, 1-based (`pending.step`)}
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              description: exactly one of accept, expert, substitute
              properties:
                accept: {type: boolean, enum: [true], description: run the proposed action}
                expert: {type: boolean, enum: [true], description: "the simulator's scripted expert's action for this step (SimControl.ExpertAction)"}
                substitute:
                  type: object
                  description: one of pixel, voxel, position_m
                  properties:
                    pixel: {type: array, items: {type: number}, minItems: 2, maxItems: 2, description: '[u, v] in the pending observation''s first camera; back-projected at its depth'}
                    voxel: {type: array, items: {type: integer}, minItems: 3, maxItems: 3, description: the cell grid's voxel}
                    position_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: robot base frame, metres}
                rotation: {type: array, items: {type: integer}, minItems: 3, maxItems: 3, description: 'with substitute: [roll, pitch, yaw] bins; absent: the proposal''s'}
                suction_on: {type: boolean, description: "with substitute; absent: the proposal's"}
            example: {substitute: {pixel: [320, 240]}, rotation: [0, 0, 36]}
      responses:
        '200':
          description: Accepted; the step executes it
          content:
            application/json:
              schema:
                type: object
                properties:
                  decision: {type: object, properties: {id: {type: integer}, verdict: {type: string, enum: [accepted]}}}
                  command: {$ref: '#/components/schemas/Job'}
        '202':
          description: Stored; the gateway running the job has not judged it yet (verdict `submitted`)
        '400':
          description: A malformed decision; the message names the field
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404':
          description: Unknown job, or `n` is not the pending step
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '409':
          description: The job is not awaiting the operator
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
        '422':
          description: >
            Refused before any motion (code decision_refused): a target outside the workspace bounds
            or grid, a pixel outside the image or without depth, rotation bins out of range, or the
            expert unavailable; the job keeps waiting for another decision
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Error'}
  /v1/commands/{id}/steps/{n}/observation.png:
    get:
      summary: The first camera's image of the observation the pending step's proposal was made from
      description: Served by the gateway running the job (404 from the others)
      parameters:
        - {$ref: '#/components/parameters/Id'}
        - {name: n, in: path, required: true, schema: {type: integer, minimum: 1}}
      responses:
        '200':
          description: PNG
          content:
            image/png: {}
        '404': {$ref: '#/components/responses/NotFound'}
  /v1/plan:
    post:
      summary: Plan a command without executing it
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [text]
              properties:
                text: {type: string, example: I want to play blackjack}
      responses:
        '200':
          description: The plan
          content:
            application/json:
              schema:
                type: object
                properties:
                  behaviors: {type: array, items: {type: string}, example: [get poker, pull up, drop box]}
                  planner: {type: string, example: embedded}
                  context:
                    type: array
                    items:
                      type: object
                      properties:
                        id: {type: string}
                        kind: {type: string, enum: [scene, behavior, object, example]}
                        text: {type: string}
                        score: {type: number}
                  latency_ms: {type: number}
                  fallback_reason: {type: string, description: set when the configured planner failed and the embedded one answered}
                  confidence: {type: number, description: 'the planner''s confidence, 0..1 (0: not estimated)'}
                  rationale: {type: string, description: which example each part of the command was aligned with}
                  not_understood: {type: array, items: {type: string}, description: words of a descriptive clause the plan does not use}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '422':
          description: >-
            The behavior library cannot express the command, or the planner is not sure enough: code
            "infeasible", message "infeasible: <reason>", candidates ("did you mean ..." commands, best
            first, possibly empty), not_understood (words no part of the plan uses)
          content:
            application/json:
              schema:
                type: object
                properties:
                  error:
                    type: object
                    properties:
                      code: {type: string, example: infeasible}
                      message: {type: string, example: "infeasible: not understood: 'red' (the rest reads as 'put the poker in the box')"}
                      candidates: {type: array, items: {type: string}, example: [put the poker in the box]}
                      not_understood: {type: array, items: {type: string}, example: [red]}
        '503': {$ref: '#/components/responses/Unavailable'}
  /v1/behaviors:
    get:
      summary: The brain's behavior library
      responses:
        '200':
          description: Behaviors
          content:
            application/json:
              schema:
                type: object
                properties:
                  behaviors:
                    type: array
                    items:
                      type: object
                      properties:
                        name: {type: string}
                        effect: {type: string}
                        restrictions: {type: string}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '503': {$ref: '#/components/responses/Unavailable'}
    post:
      summary: Teach the brain a behavior
      description: >
        Adds a behavior to the brain's library at run time as its behavior document (`command`
        the name, `text` the description followed by " Restrictions: " and the restrictions when
        given). The brain persists it in its database and plans with it from its answer on. A
        command of a shape no example has also needs an example (POST /v1/knowledge).
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              required: [name, description]
              additionalProperties: false
              properties:
                name: {type: string, minLength: 1, maxLength: 200, example: get pink block, description: 'the behavior, as the planner names it and the actor reads it (bytes, one line)'}
                description: {type: string, minLength: 1, maxLength: 4096, example: 'Lowers the suction cup onto the pink toy block and switches suction on, so the block is held.', description: "what it does (its effect); may not contain ' Restrictions: '"}
                restrictions: {type: string, maxLength: 4096, example: The pink block must be free on top.}
      responses:
        '201':
          description: Added; Location is /v1/knowledge/{id}
          headers:
            Location: {schema: {type: string}, description: '/v1/knowledge/{id}'}
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: string, example: behavior/admin-924335}
                  kind: {type: string, example: behavior}
                  name: {type: string, example: get pink block}
        '400': {$ref: '#/components/responses/KnowledgeRefused'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '504': {$ref: '#/components/responses/Timeout'}
  /v1/knowledge:
    get:
      summary: The brain's knowledge-base documents
      parameters:
        - {name: kind, in: query, schema: {type: string, enum: [behavior, object, scene, example]}, description: 'only this kind (absent: every kind)'}
      responses:
        '200':
          description: The documents, in the brain's order
          content:
            application/json:
              schema:
                type: object
                properties:
                  documents: {type: array, items: {$ref: '#/components/schemas/KnowledgeDocument'}}
        '400': {$ref: '#/components/responses/KnowledgeRefused'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '503': {$ref: '#/components/responses/Unavailable'}
    post:
      summary: Add a document of any kind to the brain's knowledge base
      description: >
        The brain's document as its contract has it (proto/behact/v1/brain.proto Document). The
        brain checks it against its library (an example's behaviors must all be in it) and
        persists it; plans use it from its answer on.
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/KnowledgeDocumentIn'}
            examples:
              example:
                value: {kind: example, command: pick up the pink block, behaviors: [get pink block, pull up]}
              behavior:
                value: {kind: behavior, command: get pink block, text: 'Lowers the suction cup onto the pink toy block. Restrictions: The pink block must be free on top.'}
              object:
                value: {kind: object, command: cup, text: A white mug., behaviors: [mug, coffee cup]}
              scene:
                value: {kind: scene, text: The table is white and 1.2 m wide.}
      responses:
        '201':
          description: Added; Location is /v1/knowledge/{id}
          headers:
            Location: {schema: {type: string}, description: '/v1/knowledge/{id}'}
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: string, example: example/admin-817469}
                  kind: {type: string, example: example}
                  name: {type: string, description: a behavior's name}
        '400': {$ref: '#/components/responses/KnowledgeRefused'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '504': {$ref: '#/components/responses/Timeout'}
  /v1/knowledge/{id}:
    parameters:
      - name: id
        in: path
        required: true
        schema: {type: string}
        description: a document's id; ids hold slashes (behavior/41/left_of_blue_block), sent as they are or percent-encoded
    get:
      summary: One document of the knowledge base
      responses:
        '200':
          description: The document
          content:
            application/json:
              schema: {$ref: '#/components/schemas/KnowledgeDocument'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
    delete:
      summary: Remove a document from the knowledge base
      description: >
        The brain removes it from its database; a document of its KB file leaves a tombstone, so it
        stays removed across restarts.
      responses:
        '204': {description: Removed}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '504': {$ref: '#/components/responses/Timeout'}
  /v1/cells:
    get:
      summary: The cell registry, shared by every gateway on the database
      description: >
        Each cell is an arm with its bridge (and simulator when simulated). A cell runs one job at
        a time, held by a gateway's lease; `busy` while the lease holds, else `offline` when the
        last probe of its arm failed (`error` says why), else `idle`.
      responses:
        '200':
          description: Cells by name, and the gateway that answered
          content:
            application/json:
              schema:
                type: object
                properties:
                  gateway: {type: string}
                  cells:
                    type: array
                    items:
                      type: object
                      properties:
                        name: {type: string}
                        state: {type: string, enum: [idle, busy, offline]}
                        bridge: {type: string, example: '127.0.0.1:50054'}
                        sim: {type: string, nullable: true}
                        job: {type: string, nullable: true, description: the job holding the cell}
                        gateway: {type: string, nullable: true, description: the gateway running it}
                        probed_ms: {type: integer, description: when the arm was last probed}
                        error: {type: string, description: the last probe's failure (offline only)}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /v1/camera/latest.png:
    get:
      summary: The latest camera image from the robot bridge (PNG)
      parameters:
        - name: cell
          in: query
          schema: {type: string}
          description: a cell this gateway drives (default its first); 404 for another
      responses:
        '200':
          description: PNG image; headers X-Camera-Name and X-Camera-Stamp-Ns
          content:
            image/png:
              schema: {type: string, format: binary}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /healthz:
    get:
      summary: Liveness
      security: []
      responses:
        '200': {description: '{"status": "ok"}'}
  /readyz:
    get:
      summary: >
        Readiness: every service a job needs answers its health check, and the arm behind the
        bridge is live (the bridge's Observe returns fresh joint states and camera frames;
        "arm" in services). Needed: brain, bridge, arm, the actor (actor source), the sim when
        one is configured (expert, scene reset, success check), and the database when it is
        PostgreSQL. With several cells, bridge, arm and sim hold when any cell has them, and
        "<cell>/arm" etc. tell each cell's.
      security: []
      responses:
        '200': {description: '{"ready": true, "services": {"brain": "serving", "arm": "serving", ...}}'}
        '503': {description: 'not ready; same body with "ready": false, and Retry-After'}
  /metrics:
    get:
      summary: Prometheus metrics (text format 0.0.4)
      security: []
      responses:
        '200':
          description: behact_gateway_http_requests_total, behact_gateway_jobs_total, behact_gateway_service_failures_total, behact_gateway_jobs_queued, behact_gateway_jobs_running, behact_gateway_step_seconds, behact_gateway_plan_seconds, behact_gateway_job_seconds
          content:
            text/plain: {schema: {type: string}}
components:
  securitySchemes:
    bearer: {type: http, scheme: bearer}
  parameters:
    Id:
      name: id
      in: path
      required: true
      schema: {type: string}
  schemas:
    Error:
      type: object
      properties:
        error:
          type: object
          properties:
            code: {type: string, example: invalid_argument}
            message: {type: string}
            field:
              type: string
              example: name
              description: on the knowledge-base routes' 400 answers, the body field (or query parameter) refused
    KnowledgeDocumentIn:
      type: object
      required: [kind]
      additionalProperties: false
      description: >
        `behavior`: `command` its name (at most 200 bytes), `text` its effect, optionally followed by
        " Restrictions: " and its restrictions (both required). `object`: `command` its name, `text`
        its description (both required), `behaviors` its aliases. `example`: `command` and
        `behaviors` (1..10 library behavior names, required), `text` an optional note. `scene`:
        `text` (required). Texts are at most 4096 bytes; no control characters (texts may hold line
        breaks).
      properties:
        kind: {type: string, enum: [behavior, object, scene, example]}
        text: {type: string, maxLength: 4096}
        command: {type: string}
        behaviors: {type: array, items: {type: string}}
        id: {type: string, minLength: 1, maxLength: 200, description: 'absent: the brain assigns KIND/admin-N'}
    KnowledgeDocument:
      type: object
      description: >
        A document as the brain holds it (the KnowledgeDocumentIn shape with its id), plus `name`,
        `effect` and `restrictions` for a behavior and `name` and `aliases` for an object.
      properties:
        id: {type: string, example: behavior/admin-924335}
        kind: {type: string, enum: [behavior, object, scene, example]}
        text: {type: string}
        command: {type: string}
        behaviors: {type: array, items: {type: string}}
        name: {type: string, example: get pink block}
        effect: {type: string}
        restrictions: {type: string}
        aliases: {type: array, items: {type: string}}
    StepError:
      type: object
      nullable: true
      properties:
        code:
          type: string
          example: unavailable
          description: >-
            a canonical code name (unavailable, deadline_exceeded, internal, ...), "cancelled", "aborted"
            (the gateway restarted), "infeasible" when the behavior library cannot express the command
            (message "infeasible: <reason>"), or "verification_failed" when every step executed and the
            sim's check says the task is not done
        message: {type: string, example: 'actor: Predict failed (unavailable: service not reachable): ...'}
    Step:
      type: object
      properties:
        behavior: {type: string, example: get poker}
        status:
          type: string
          enum: [pending, running, succeeded, failed, cancelled, skipped]
          description: >
            succeeded = executed (the bridge reached the step's pose; verification is the job's);
            skipped = never ran (a dry run, or after the step that failed)
        action:
          type: object
          nullable: true
          properties:
            voxel: {type: array, items: {type: integer}, minItems: 3, maxItems: 3}
            rotation: {type: array, items: {type: integer}, minItems: 3, maxItems: 3, description: roll, pitch, yaw bins}
            suction_on: {type: boolean}
            source: {type: string, enum: [actor, expert]}
            confidence: {type: object, description: actor only}
            tool_pose: {type: object, description: expert only; the metric keyframe that was executed}
        timings_ms:
          type: object
          description: observe, predict or expert, execute, total (and actor_queue, actor_compute)
          additionalProperties: {type: number}
        result:
          type: object
          nullable: true
          description: the bridge's outcome (position_error_m, orientation_error_rad, holding, bridge_timings_ms, ...)
        error: {$ref: '#/components/schemas/StepError'}
    Job:
      type: object
      properties:
        id: {type: string}
        text: {type: string}
        dry_run: {type: boolean}
        action_source: {type: string, enum: [actor, expert]}
        conditioning: {type: string, enum: [behavior, command]}
        requested_steps: {type: integer, description: 'the `steps` of a command-conditioned job; 0 otherwise'}
        status:
          type: string
          enum: [queued, planning, executing, awaiting_operator, succeeded, executed, failed, cancelled]
          description: >
            succeeded = executed and verified by the sim's check; executed = executed, not verified
            (no check available); failed with error code verification_failed = executed, and the check
            says the task is not done; awaiting_operator = a supervised job waits for the decision on
            `pending`
        supervised: {type: boolean, description: "the operator decides each step's action (from submit, or from an interrupt on)"}
        pending:
          type: object
          nullable: true
          description: the step awaiting the operator; null unless status is awaiting_operator
          properties:
            step: {type: integer, description: 1-based}
            behavior: {type: string}
            proposed:
              type: object
              properties:
                voxel: {type: array, items: {type: integer}}
                rotation: {type: array, items: {type: integer}, description: roll, pitch, yaw bins}
                suction_on: {type: boolean}
                confidence: {type: object, properties: {translation: {type: number}, rotation: {type: number}, suction: {type: number}}}
                tool_position_m: {type: array, items: {type: number}, nullable: true, description: the voxel centre, robot base frame}
                pixel: {type: array, items: {type: integer}, nullable: true, description: "[u, v], its projection into the pending observation's first camera"}
            since_ms: {type: integer}
            deadline_ms: {type: integer, description: the job fails unless decided by then (--supervision-timeout-ms)}
            refused: {type: object, properties: {decision: {type: integer}, reason: {type: string}}, description: the last refused decision}
        corrected_steps: {type: integer, description: steps whose action the operator replaced (substitute or expert)}
        corrections_error: {type: string, nullable: true, description: why the corrections episode could not be written}
        planner: {type: string, description: 'the brain''s planner; "none" for command conditioning'}
        plan:
          type: object
          nullable: true
          description: >
            How the brain planned it: `confidence`, `rationale` and (when the configured planner failed
            and the embedded one answered) `fallback_reason` for a plan; `candidates` ("did you mean")
            for an infeasible command; `not_understood`, the words no part of the plan used. Null
            before planning and for command conditioning.
          properties:
            confidence: {type: number}
            rationale: {type: string}
            fallback_reason: {type: string}
            candidates: {type: array, items: {type: string}}
            not_understood: {type: array, items: {type: string}}
        behaviors:
          type: array
          items: {type: string}
          description: the plan (command conditioning repeats the text `requested_steps` times)
        steps: {type: array, items: {$ref: '#/components/schemas/Step'}}
        error: {$ref: '#/components/schemas/StepError'}
        check:
          type: object
          nullable: true
          description: >
            the simulator's success judgement after the last step, when a sim is configured:
            {"success", "reason"}, or {"error"} when the check call failed (the job is then `executed`)
        recording:
          type: string
          nullable: true
          description: >
            With the gateway's `--record-dir DIR`: the MCAP file the bridge records the job into,
            `DIR/<id>.mcap` (ROS 2 CDR with ros2msg schemas: joint states, /tf, cameras, the trajectory
            and suction commands, and at the end the job's JSON on /behact/job and its plan on
            /behact/plan). Set once the recording has started; the file is closed before the job's
            status turns terminal. Null when the job was not recorded (no record dir, a dry run, or a
            job that ended before executing).
        recording_error:
          type: string
          nullable: true
          description: >
            Why the recording could not be started or closed ("bridge: StartRecording failed
            (failed_precondition): ..."); a recording failure never fails the job, it shows here.
        cell:
          type: string
          nullable: true
          description: the cell asked for, and once claimed the cell it runs on
        gateway:
          type: string
          nullable: true
          description: >
            the gateway that claimed the job (its --gateway-id); after a lost lease, the gateway
            that failed it
        created_ms: {type: integer}
        updated_ms: {type: integer}
  responses:
    BadRequest:
      description: Malformed JSON, missing or non-string text, bad field types
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    KnowledgeRefused:
      description: >
        A refused document; `field` names the field: missing, blank or not a string, a name over 200
        bytes, a text over 4096 bytes, control characters, an unknown kind or field
        (invalid_argument); a behavior name the library already has (already_exists, field `name`
        or, on POST /v1/knowledge, `command`; the message names the behavior). The brain's own
        refusals (an example naming a behavior the library lacks) are invalid_argument with its
        message and no field.
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
          example: {error: {code: already_exists, field: name, message: "'name': behavior 'get pink block' is already in the library"}}
    Unauthorized:
      description: Missing or wrong bearer token (WWW-Authenticate Bearer)
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    CrossOrigin:
      description: An Origin that is neither the gateway's own nor in --cors-origin (cross_origin_refused)
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    UnsupportedMediaType:
      description: A body sent without Content-Type application/json (unsupported_media_type)
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    MisdirectedRequest:
      description: A Host the gateway does not serve (misdirected_request; add it with --allowed-host)
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    NotFound:
      description: Unknown id or route
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    TooLarge:
      description: Body over 64 KB
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    Timeout:
      description: The brain did not answer within the plan deadline (deadline_exceeded)
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
    Unavailable:
      description: Queue full (Retry-After 5) or a needed service down (Retry-After 1)
      headers:
        Retry-After: {schema: {type: integer}}
      content:
        application/json:
          schema: {$ref: '#/components/schemas/Error'}
