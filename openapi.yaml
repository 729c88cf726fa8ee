openapi: 3.1.0
info:
  title: sgnav
  version: 1.0.0
  summary: Navigation brain for robot fleets (SG-Nav object-goal navigation as a service)
  description: |
    A robot opens a session with a goal category, then posts posed depth (and optional RGB)
    frames with 2D detections; every frame is answered with the next discrete action, a
    waypoint and path, and an explanation. The same contract is served over gRPC
    (`sgnav.v1.Navigator`, see proto/sgnav/v1/navigator.proto) on the same port.

    Conventions: world frame right-handed, z up, metres. Camera frame OpenCV optical
    (x right, y down, z forward). Poses are camera-to-world, orientation `[qx, qy, qz, qw]`.

    Access: with API keys configured (`[[auth.keys]]`), every operation except the probes,
    the dashboard's static files and (when `auth.metrics = "open"`) `/metrics` needs
    `Authorization: Bearer <key>`. A key's role decides what it may do: `robot` creates
    sessions and uses only its own, `viewer` reads every session, `admin` does everything;
    the README's authorization matrix has the full table. With no keys configured (loopback
    only, unless `--insecure`) every caller is an admin.

    Errors are `application/problem+json` (RFC 9457) with a stable `type`
    `urn:sgnav:problem:<slug>`: malformed-request (400), unauthenticated (401: no key or
    an unknown one; `WWW-Authenticate: Bearer`), forbidden (403: the key's role or the
    session's owner does not allow it), session-not-found (404),
    route-not-found (404), snapshot-gone (404), method-not-allowed (405), stale-sequence (409),
    payload-too-large (413), invalid-input (422), unsupported-option (422),
    session-busy (429, Retry-After), too-many-sessions (429, Retry-After),
    quota-exceeded (429, Retry-After: the key's live sessions or frame rate),
    session-failed (500), internal (500), draining (503),
    storage-unavailable (503, Retry-After: the session store did not take the record; nothing
    was acknowledged, so re-sending the same request is safe), session-owned-elsewhere
    (503, Retry-After: in a cluster another node owns the session; nothing was done, so
    re-sending is safe, and this node takes the session over once that node's lease runs
    out).
  license:
    name: Apache-2.0
security:
  - bearer: []
paths:
  /v1/sessions:
    post:
      operationId: createSession
      summary: Open a navigation session for one robot
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: '#/components/schemas/CreateSessionRequest' }
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '201':
          description: Session created; `Location` names it.
          headers:
            Location:
              schema: { type: string }
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Session' }
          links:
            GetSession: { $ref: '#/components/links/GetSession' }
            SubmitFrame: { $ref: '#/components/links/SubmitFrame' }
            GetGraph: { $ref: '#/components/links/GetGraph' }
            GetMap: { $ref: '#/components/links/GetMap' }
            ListDecisions: { $ref: '#/components/links/ListDecisions' }
            SessionEvents: { $ref: '#/components/links/SessionEvents' }
            SessionEventsTicket: { $ref: '#/components/links/SessionEventsTicket' }
            DeleteSession: { $ref: '#/components/links/DeleteSession' }
        '400': { $ref: '#/components/responses/Problem' }
        '413': { $ref: '#/components/responses/Problem' }
        '422': { $ref: '#/components/responses/Problem' }
        '429': { $ref: '#/components/responses/Busy' }
        '503': { $ref: '#/components/responses/Problem' }
    get:
      operationId: listSessions
      summary: All live sessions, oldest first; optionally the recently closed ones too
      parameters:
        - name: include_recent
          in: query
          required: false
          description: |
            Also list the closed and failed sessions the service still keeps (their final
            state, outcome and close reason), newest first after the live ones. How many and
            for how long is bounded by `history.recent_sessions` and `history.recent_ttl_s`.
            With a store, those are the sessions closed that recently by any node, before a
            restart too.
          schema: { type: boolean, default: false }
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '200':
          description: Sessions
          content:
            application/json:
              schema: { $ref: '#/components/schemas/SessionList' }
        '400': { $ref: '#/components/responses/Problem' }
  /v1/sessions/{id}:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      operationId: getSession
      summary: One session's state
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '200':
          description: Session
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Session' }
        '404': { $ref: '#/components/responses/Problem' }
        '503': { $ref: '#/components/responses/Problem' }
    delete:
      operationId: deleteSession
      summary: Close a session and free its state
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '204':
          description: Closed
          links:
            # A closed session is gone from the live ones (404) but its history stays
            # readable for history.recent_ttl_s.
            SessionGone:
              operationId: getSession
              parameters: { id: '$request.path.id' }
            ClosedHistory:
              operationId: listDecisions
              parameters: { id: '$request.path.id' }
        '404': { $ref: '#/components/responses/Problem' }
        '503': { $ref: '#/components/responses/Problem' }
  /v1/sessions/{id}/frames:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    post:
      operationId: submitFrame
      summary: Submit a posed frame; get the next decision
      description: |
        Frames are processed in order. Re-sending the last `seq` returns the same decision
        without reprocessing; an older `seq` is a 409. When the session's mailbox is full
        the answer is 429 with `Retry-After`.
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: '#/components/schemas/Frame' }
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '200':
          description: Decision for this frame
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Decision' }
          links:
            # The same session after this decision: its map as of this step, its history
            # and graph, and closing it.
            MapAtStep:
              operationId: getMap
              parameters: { id: '$request.path.id', step: '$response.body#/step' }
            DecisionsSoFar:
              operationId: listDecisions
              parameters: { id: '$request.path.id' }
            GraphNow:
              operationId: getGraph
              parameters: { id: '$request.path.id' }
            Close:
              operationId: deleteSession
              parameters: { id: '$request.path.id' }
        '400': { $ref: '#/components/responses/Problem' }
        '404': { $ref: '#/components/responses/Problem' }
        '409': { $ref: '#/components/responses/Problem' }
        '413': { $ref: '#/components/responses/Problem' }
        '422': { $ref: '#/components/responses/Problem' }
        '429': { $ref: '#/components/responses/Busy' }
        '500': { $ref: '#/components/responses/Problem' }
        '503': { $ref: '#/components/responses/Problem' }
  /v1/sessions/{id}/graph:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      operationId: getGraph
      summary: The session's scene graph, versioned; or the graph as it was at a version
      description: |
        Without `version`: the live graph (or, for a recently closed session, its last
        version). With `version`: the graph exactly as it was at the newest version at or
        before it (versions the graph skipped come back as the one before them). Every
        version is kept as its changes from the one before, at most `history.graph_changes`
        node and edge changes per session; past that the oldest versions go first, and
        asking for one is a 404 (`snapshot-gone`).
      parameters:
        - name: version
          in: query
          required: false
          schema: { type: integer, minimum: 0, maximum: 18446744073709551615 }
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '200':
          description: Scene graph
          content:
            application/json:
              schema: { $ref: '#/components/schemas/SceneGraph' }
        '400': { $ref: '#/components/responses/Problem' }
        '404': { $ref: '#/components/responses/Problem' }
        '503': { $ref: '#/components/responses/Problem' }
  /v1/sessions/{id}/decisions:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      operationId: listDecisions
      summary: The session's decisions in seq order, paged; live and recently closed sessions
      description: |
        Decisions are kept in memory in a bounded ring per session (`history.decisions`,
        `dropped` counts the oldest ones gone). A session that closed or failed stays
        readable here (and in `GET /v1/sessions?include_recent=true`, `/graph` and
        `/map.png`) for `history.recent_ttl_s` seconds, at most `history.recent_sessions`
        of them. With a store, a closed session's decisions are paged from it (all of them,
        until `storage.retention_closed_s`), and its first read after a restart or on
        another node reads its graph and map back from its stored frames (the request
        waits for that replay). Page with `after_seq` = the previous page's
        `next_after_seq`.
      parameters:
        - name: after_seq
          in: query
          required: false
          description: Only decisions with a larger seq; from the oldest kept when absent
          schema: { type: integer, minimum: 0, maximum: 18446744073709551615 }
        - name: limit
          in: query
          required: false
          schema: { type: integer, minimum: 1, maximum: 1000, default: 200 }
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '200':
          description: One page of decisions
          content:
            application/json:
              schema: { $ref: '#/components/schemas/DecisionPage' }
        '400': { $ref: '#/components/responses/Problem' }
        '404': { $ref: '#/components/responses/Problem' }
        '503': { $ref: '#/components/responses/Problem' }
  /v1/sessions/{id}/map.png:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      operationId: getMap
      summary: Top-down occupancy map as a PNG
      description: |
        For a recently closed session, the map as it was when the session ended. With
        `step`, the map as it was after an earlier decision: the newest snapshot kept at or
        before that step (the history keeps at most `history.map_snapshots` per session,
        spread over the whole run; `x-sgnav-map-step` says which step it is), or 404
        (`snapshot-gone`) when none that old is kept.
        One pixel per map cell, north (+y) up. Grey unknown, white free, black obstacle,
        green frontier, blue trajectory, red agent, orange goal candidates. The headers give
        the world position of the image's lower-left corner and the cell size.
      parameters:
        - name: step
          in: query
          required: false
          description: The map as it was after the decision at this step
          schema: { type: integer, minimum: 0, maximum: 18446744073709551615 }
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '200':
          description: PNG image
          headers:
            x-sgnav-origin-x-m: { schema: { type: number } }
            x-sgnav-origin-y-m: { schema: { type: number } }
            x-sgnav-cell-m: { schema: { type: number } }
            x-sgnav-map-step: { description: "With `step`: the step of the snapshot returned", schema: { type: integer } }
          content:
            image/png:
              schema: { type: string, contentMediaType: image/png }
        '400': { $ref: '#/components/responses/Problem' }
        '404': { $ref: '#/components/responses/Problem' }
        '503': { $ref: '#/components/responses/Problem' }
        '500': { $ref: '#/components/responses/Problem' }
  /v1/sessions/{id}/export:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      operationId: exportSession
      summary: The session as a bag, for `sgnav replay`
      description: |
        Newline-delimited JSON read from the session store: a header line (`format`
        "sgnav-bag", `version` 1, the session's creation request, its creation and close
        times, its final state when closed, and `frames`, the number of frame lines that
        follow), then one line per acknowledged frame in seq order: `seq`, `stored_at_s`,
        `frame_pb` (the frame as the wire protobuf `Frame`, standard base64) and
        `decision` (the decision sent, as in `listDecisions`), and for a `reasoner: llm`
        session `reasoner_tape` (the reasoner's answers the frame's step consumed, which
        `sgnav replay` answers it from). Live and closed sessions, until
        `storage.retention_closed_s` has passed. A server without a store
        (`storage.url = "none"`) answers 422 `unsupported-option`. A body shorter than its
        header's `frames` was cut short by a store error.
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '200':
          description: The bag
          headers:
            content-disposition: { schema: { type: string } }
          content:
            application/x-ndjson:
              schema: { type: string }
        '404': { $ref: '#/components/responses/Problem' }
        '422': { $ref: '#/components/responses/Problem' }
        '503': { $ref: '#/components/responses/Problem' }
  /v1/sessions/{id}/events:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      operationId: sessionEvents
      parameters:
        - name: ticket
          in: query
          required: false
          description: A ticket from POST /v1/sessions/{id}/events/ticket, for clients that cannot send the Authorization header
          schema: { type: string }
      summary: Server-sent events of decisions and graph versions
      description: |
        Event names: `session` (the Session, first), `decision` (a Decision), `graph`
        (`{version, nodes, edges}`), `lagged` (`{missed}` when the client fell behind),
        `closed` (`{reason}`; the stream then ends). The stream also ends when the server
        drains.
      security:
        - bearer: []
        - eventsTicket: []
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '200':
          description: Event stream
          content:
            text/event-stream:
              schema: { $ref: '#/components/schemas/SessionEvent' }
        '404': { $ref: '#/components/responses/Problem' }
        '503': { $ref: '#/components/responses/Problem' }
  /v1/sessions/{id}/events/ticket:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    post:
      operationId: sessionEventsTicket
      summary: A short-lived ticket that opens this session's event stream
      description: |
        For clients that cannot send headers on an event stream (a browser's EventSource):
        open `GET /v1/sessions/{id}/events?ticket=<ticket>` before `expires_at_s`. The
        ticket names this session and the caller's key (not the key itself), is checked
        when the stream opens, and is valid on the node that issued it.
      security:
        - bearer: []
      responses:
        '200':
          description: The ticket
          content:
            application/json:
              schema: { $ref: '#/components/schemas/EventsTicket' }
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '404': { $ref: '#/components/responses/Problem' }
        '503': { $ref: '#/components/responses/Problem' }
  /v1/llm:
    get:
      operationId: llmStatus
      summary: The shared LLM pool (endpoints, breakers, queue, caches, per-session counters)
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '200':
          description: Pool status; only `enabled` when no llm.endpoints are configured
          content:
            application/json:
              schema: { $ref: '#/components/schemas/LlmStatus' }
  /healthz:
    get:
      operationId: healthz
      summary: Liveness
      security: []
      responses:
        '200':
          description: Alive
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Health' }
  /readyz:
    get:
      operationId: readyz
      summary: Readiness; 503 while draining or while the session store does not answer
      security: []
      responses:
        '200':
          description: Ready
          content:
            application/json:
              schema: { $ref: '#/components/schemas/Health' }
        '503': { $ref: '#/components/responses/Problem' }
  /metrics:
    get:
      operationId: metrics
      summary: Prometheus metrics (OpenMetrics text)
      security:
        - bearer: []
        - {}
      responses:
        '401': { $ref: '#/components/responses/Problem' }
        '403': { $ref: '#/components/responses/Problem' }
        '200':
          description: Metrics
          content:
            application/openmetrics-text:
              schema: { type: string }
  /:
    get:
      operationId: dashboard
      summary: Live web dashboard (HTML page)
      description: |
        A page that reads only this public API: live and recent sessions; per session the
        occupancy map with the trajectory and targets, the scene graph, the explanation and
        timings, and a timeline over the session's decision history (the graph as it was at
        each step); and fleet and LLM plots from `/metrics` and `/v1/llm`.
        Served with `Cache-Control: no-cache` and a strong `ETag` (304 on `If-None-Match`).
      security: []
      responses:
        '200':
          description: The dashboard page
          headers:
            ETag: { schema: { type: string } }
            Cache-Control: { schema: { type: string, const: no-cache } }
          content:
            text/html:
              schema: { type: string }
        '304': { description: Not modified (the `If-None-Match` tag matched) }
  /assets/{file}:
    get:
      operationId: dashboardAsset
      summary: "The dashboard's style sheet and top-level ES modules (main.js, api.js, sessions.js, fleet.js and helpers)"
      parameters:
        - name: file
          in: path
          required: true
          schema: { type: string, examples: [main.js, style.css] }
      security: []
      responses:
        '200':
          description: The file, with its content type
          headers:
            ETag: { schema: { type: string } }
            Cache-Control: { schema: { type: string, const: no-cache } }
          content:
            text/javascript:
              schema: { type: string }
            text/css:
              schema: { type: string }
        '304': { description: Not modified (the `If-None-Match` tag matched) }
        '404': { $ref: '#/components/responses/Problem' }
  /assets/session/{file}:
    get:
      operationId: dashboardSessionModule
      summary: "The dashboard's session-view ES modules (view.js, stream.js, timeline.js, map.js, graph.js and helpers)"
      parameters:
        - name: file
          in: path
          required: true
          schema: { type: string, examples: [view.js, map.js] }
      security: []
      responses:
        '200':
          description: The file, with its content type
          headers:
            ETag: { schema: { type: string } }
            Cache-Control: { schema: { type: string, const: no-cache } }
          content:
            text/javascript:
              schema: { type: string }
            text/css:
              schema: { type: string }
        '304': { description: Not modified (the `If-None-Match` tag matched) }
        '404': { $ref: '#/components/responses/Problem' }
  /assets/vendor/{file}:
    get:
      operationId: dashboardVendorModule
      summary: 'The bundled graph and chart libraries (libs.js: cytoscape.js with fcose, and uPlot, from npm at build time), or a module saying they are absent'
      parameters:
        - name: file
          in: path
          required: true
          schema: { type: string, examples: [libs.js] }
      security: []
      responses:
        '200':
          description: The file, with its content type
          headers:
            ETag: { schema: { type: string } }
            Cache-Control: { schema: { type: string, const: no-cache } }
          content:
            text/javascript:
              schema: { type: string }
            text/css:
              schema: { type: string }
        '304': { description: Not modified (the `If-None-Match` tag matched) }
        '404': { $ref: '#/components/responses/Problem' }
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: An API key (`sgk_...`) from `sgnav keys new`; the server keeps only its SHA-256.
    eventsTicket:
      type: apiKey
      in: query
      name: ticket
      description: A ticket from POST /v1/sessions/{id}/events/ticket; opens only that session's event stream.
  links:
    # From the Session that POST /v1/sessions answers (its `session_id`) to that session's
    # operations; the stateful API tests (scripts/test_api_fuzz.sh) follow them.
    GetSession:
      operationId: getSession
      parameters: { id: '$response.body#/session_id' }
    SubmitFrame:
      operationId: submitFrame
      parameters: { id: '$response.body#/session_id' }
    GetGraph:
      operationId: getGraph
      parameters: { id: '$response.body#/session_id' }
    GetMap:
      operationId: getMap
      parameters: { id: '$response.body#/session_id' }
    ListDecisions:
      operationId: listDecisions
      parameters: { id: '$response.body#/session_id' }
    SessionEvents:
      operationId: sessionEvents
      parameters: { id: '$response.body#/session_id' }
    SessionEventsTicket:
      operationId: sessionEventsTicket
      parameters: { id: '$response.body#/session_id' }
    DeleteSession:
      operationId: deleteSession
      parameters: { id: '$response.body#/session_id' }
  parameters:
    SessionId:
      name: id
      in: path
      required: true
      schema: { type: string }
  responses:
    Problem:
      description: RFC 9457 problem details
      content:
        application/problem+json:
          schema: { $ref: '#/components/schemas/Problem' }
    Busy:
      description: Mailbox full or session limit reached; retry after the given seconds
      headers:
        Retry-After:
          schema: { type: integer }
      content:
        application/problem+json:
          schema: { $ref: '#/components/schemas/Problem' }
  schemas:
    Problem:
      type: object
      required: [type, title, status, detail]
      properties:
        type: { type: string, examples: ['urn:sgnav:problem:invalid-input'] }
        title: { type: string }
        status: { type: integer }
        detail: { type: string }
        field: { type: string, description: JSON path of the offending field }
    Camera:
      type: object
      additionalProperties: false
      required: [width, height]
      description: |
        Either `hfov_deg` alone, or `fx` (with optional `fy`, `cx`, `cy`; defaults fy = fx and
        the image centre). `cx` must lie in `[0, width)` and `cy` in `[0, height)`.
      properties:
        width: { type: integer, minimum: 1, maximum: 4096 }
        height: { type: integer, minimum: 1, maximum: 4096 }
        fx: { type: number, exclusiveMinimum: 0 }
        fy: { type: number, exclusiveMinimum: 0 }
        cx: { type: number, minimum: 0 }
        cy: { type: number, minimum: 0 }
        hfov_deg: { type: number, exclusiveMinimum: 1, exclusiveMaximum: 179 }
      oneOf:
        - required: [fx]
          not: { required: [hfov_deg] }
        - required: [hfov_deg]
          not:
            anyOf:
              - required: [fx]
              - required: [fy]
              - required: [cx]
              - required: [cy]
    Agent:
      type: object
      additionalProperties: false
      properties:
        height_m: { type: number, exclusiveMinimum: 0, maximum: 5, description: 'Body height; points up to it above the floor are obstacles (default 1.5). Must also exceed the server''s map.obstacle_min_height_m (0.1 by default)' }
        radius_m: { type: number, exclusiveMinimum: 0, maximum: 2, description: 'Footprint radius used to inflate obstacles (default 0.18)' }
        forward_step_m: { type: number, exclusiveMinimum: 0, maximum: 2, description: 'Length of move_forward (default 0.25)' }
        turn_deg: { type: number, minimum: 1, exclusiveMaximum: 180, description: 'Angle of turn_left/turn_right (default 30)' }
        camera_height_m: { type: number, exclusiveMinimum: 0, maximum: 5, description: 'Camera height above the floor (default 0.88); the floor is pose z minus this' }
    Options:
      type: object
      additionalProperties: false
      properties:
        policy: { type: string, enum: [fbe, random-frontier, sgnav-no-rp, sgnav], description: 'fbe: nearest frontier; random-frontier: seeded random frontier; sgnav-no-rp: scene-graph frontier scores; sgnav: scene-graph scores and re-perception' }
        reasoner: { type: string, enum: [embedded, llm], description: 'embedded: built-in commonsense tables (default); llm: the shared LLM pool (422 unsupported-option when no llm.endpoints are configured), with the embedded reasoner standing in for answers not back by the decision deadline' }
        seed: { type: integer, minimum: 0, maximum: 18446744073709551615, description: Seed for random-frontier }
        max_steps: { type: integer, minimum: 1, maximum: 100000, description: 'Step budget (default 500); at the budget the decision is stop' }
        success_distance_m: { type: number, exclusiveMinimum: 0, description: 'Stop within this top-down distance of a confirmed goal (default 1.0)' }
        sync_llm: { type: boolean, description: 'With reasoner llm only (422 otherwise): each frame waits for all of its LLM answers (up to llm.sync_timeout_ms) instead of deciding at llm.decision_deadline_ms; for reproducible evaluation (default false)' }
    CreateSessionRequest:
      type: object
      additionalProperties: false
      required: [goal, camera]
      properties:
        goal: { type: string, minLength: 1, description: 'Free-text goal category, e.g. "a toilet"; not blank, at most perception.max_label_len (64 by default) characters once trimmed and without a leading article' }
        camera: { $ref: '#/components/schemas/Camera' }
        agent: { $ref: '#/components/schemas/Agent' }
        options: { $ref: '#/components/schemas/Options' }
      examples:
        - goal: a bed
          camera: { width: 4, height: 4, hfov_deg: 90 }
          options: { policy: fbe }
    ResolvedCamera:
      type: object
      required: [width, height, fx, fy, cx, cy]
      properties:
        width: { type: integer }
        height: { type: integer }
        fx: { type: number }
        fy: { type: number }
        cx: { type: number }
        cy: { type: number }
    ResolvedAgent:
      type: object
      required: [height_m, radius_m, forward_step_m, turn_deg, camera_height_m]
      properties:
        height_m: { type: number }
        radius_m: { type: number }
        forward_step_m: { type: number }
        turn_deg: { type: number }
        camera_height_m: { type: number }
    ResolvedOptions:
      type: object
      required: [policy, reasoner, seed, max_steps, success_distance_m, sync_llm]
      properties:
        policy: { type: string }
        reasoner: { type: string }
        seed: { type: integer }
        max_steps: { type: integer }
        success_distance_m: { type: number }
        sync_llm: { type: boolean }
    Session:
      type: object
      required: [session_id, goal, goal_label, camera, agent, options, state, step, frames, mode, created_at_s, reasoning]
      properties:
        session_id: { type: string }
        goal: { type: string }
        goal_label: { type: string, description: Normalised label matched against detections }
        camera: { $ref: '#/components/schemas/ResolvedCamera' }
        agent: { $ref: '#/components/schemas/ResolvedAgent' }
        options: { $ref: '#/components/schemas/ResolvedOptions' }
        state: { type: string, enum: [active, failed, closed] }
        step: { type: integer }
        frames: { type: integer }
        mode: { $ref: '#/components/schemas/Mode' }
        last_seq: { type: [integer, 'null'] }
        created_at_s: { type: number, description: Unix time }
        last_decision_at_s: { type: [number, 'null'] }
        error: { type: [string, 'null'] }
        reasoning: { $ref: '#/components/schemas/ReasoningStats' }
        outcome:
          type: string
          enum: [unfinished, found, gave_up, budget]
          description: How the search ended (from the decision in mode done), unfinished until then
        close_reason: { type: string, enum: [deleted, idle, shutdown, dropped], description: Why it closed; absent while open }
        closed_at_s: { type: number, description: When it closed (Unix time); absent while open }
        owner: { type: string, description: Name of the API key that created the session; absent when it was created with authentication off }
    EventsTicket:
      type: object
      required: [ticket, expires_at_s]
      additionalProperties: false
      properties:
        ticket: { type: string, description: 'Pass as ?ticket= on GET /v1/sessions/{id}/events' }
        expires_at_s: { type: number, description: Unix time after which the ticket no longer opens a stream }
    SessionList:
      type: object
      required: [sessions]
      properties:
        sessions:
          type: array
          items: { $ref: '#/components/schemas/Session' }
    DecisionRecord:
      type: object
      required: [decided_at_s, graph_version, position, heading_rad, decision]
      properties:
        decided_at_s: { type: number, description: Unix time the decision was made }
        graph_version: { type: integer, description: "The scene graph's version right after this decision (for GET .../graph?version=)" }
        position:
          type: array
          items: { type: number }
          minItems: 3
          maxItems: 3
          description: "The camera position [x, y, z] of the frame that led to this decision, metres, world frame (the trajectory)"
        heading_rad: { type: number, description: "That frame's camera heading: optical axis on the floor, radians counter-clockwise from world +x" }
        decision: { $ref: '#/components/schemas/Decision' }
    DecisionPage:
      type: object
      required: [session, decisions, dropped]
      properties:
        session: { $ref: '#/components/schemas/Session' }
        decisions:
          type: array
          items: { $ref: '#/components/schemas/DecisionRecord' }
        next_after_seq: { type: integer, description: "after_seq for the next page; absent at the newest decision kept" }
        dropped: { type: integer, description: Oldest decisions no longer kept (bounded ring) }
    LlmStatus:
      type: object
      required: [enabled]
      properties:
        enabled: { type: boolean }
        template_version: { type: string, description: 'Version of the prompt templates (part of every exact-cache key)' }
        requests_sent: { type: integer, description: HTTP requests sent to endpoints (retries included) }
        endpoints:
          type: array
          items:
            type: object
            required: [name, base_url, model, dialect, breaker, in_flight, max_concurrent, requests, failures]
            properties:
              name: { type: string }
              base_url: { type: string }
              model: { type: string }
              dialect: { type: string, enum: [json_schema, json_object, none] }
              breaker: { type: string, enum: [closed, open, half_open] }
              in_flight: { type: integer }
              max_concurrent: { type: integer }
              requests: { type: integer }
              failures: { type: integer }
        queue:
          type: object
          required: [decision, edge, capacity, per_session]
          properties:
            decision: { type: integer, description: Decision-path questions waiting }
            edge: { type: integer, description: Edge-relation questions waiting }
            capacity: { type: integer }
            per_session: { type: integer }
        caches:
          type: object
          required: [category, exact, unanswerable]
          properties:
            category: { $ref: '#/components/schemas/CacheCounts' }
            exact: { $ref: '#/components/schemas/CacheCounts' }
            unanswerable: { type: integer, description: Questions whose replies were invalid twice; answered by the embedded reasoner }
        sessions:
          type: array
          items:
            type: object
            required: [session_id, submitted, cache_hits, joined_in_flight, dispatched, answered, failed, fallbacks, max_waited_dispatches, max_queue_wait_ms]
            properties:
              session_id: { type: string }
              submitted: { type: integer }
              cache_hits: { type: integer }
              joined_in_flight: { type: integer, description: Questions that joined an identical one in flight (single-flight) }
              dispatched: { type: integer }
              answered: { type: integer }
              failed: { type: integer }
              fallbacks: { type: integer }
              max_waited_dispatches: { type: integer, description: 'Most questions (of any session) dispatched while one of this session''s waited: the fairness measure' }
              max_queue_wait_ms: { type: number }
    CacheCounts:
      type: object
      required: [entries, hits, misses]
      properties:
        entries: { type: integer }
        hits: { type: integer }
        misses: { type: integer }
    ReasoningStats:
      type: object
      required: [llm_calls, llm_questions, llm_answered, llm_cache_hits, llm_failed, llm_fallbacks, llm_stand_in_scores, uncached_protocol_requests, chains_run, cache_hits]
      properties:
        llm_calls: { type: integer, description: 'Questions the LLM pool dispatched to an endpoint for this session (0 with the embedded reasoner); edge pairs merged into one prompt count one each' }
        llm_questions: { type: integer, description: Questions asked of the LLM pool, however answered }
        llm_answered: { type: integer, description: 'Questions answered by the LLM (request, cache or shared in-flight request)' }
        llm_cache_hits: { type: integer, description: Questions answered at once from the pool cache (shared by all sessions) }
        llm_failed: { type: integer, description: 'Questions that failed: deadline, breaker open, endpoint error, invalid reply' }
        llm_fallbacks: { type: integer, description: Questions the embedded reasoner answered because the LLM's failed }
        llm_stand_in_scores: { type: integer, description: 'Subgraph scores, summed over decisions, that were the embedded reasoner''s stand-in for an LLM answer not back by the decision deadline (or failed)' }
        uncached_protocol_requests: { type: integer, description: 'Requests the paper''s protocol would have sent so far without a cache: one batched edge prompt per frame with new objects, plus four chain-of-thought prompts per subgraph on every frame whose decision used subgraph scores (explore frames; re-perception frames under sgnav). No room prompts. Zero for fbe and random-frontier' }
        chains_run: { type: integer, description: Subgraph chains of thought answered by the reasoner }
        cache_hits: { type: integer, description: Subgraph chains of thought answered from the signature cache }
        cache_hit_rate: { type: [number, 'null'] }
    FrontierInfo:
      type: object
      required: [id, position, distance_m, score]
      properties:
        id: { type: integer }
        position: { $ref: '#/components/schemas/Point2' }
        distance_m: { type: number, description: Geodesic distance from the agent }
        score: { type: number, description: 'sgnav policies: Σ P_sub / D; others: 1 / distance' }
    Pose:
      type: object
      additionalProperties: false
      required: [position, orientation]
      properties:
        position:
          type: array
          items: { type: number }
          minItems: 3
          maxItems: 3
          description: '[x, y, z] metres in the world frame'
        orientation:
          type: array
          items: { type: number }
          minItems: 4
          maxItems: 4
          description: 'Camera-to-world unit quaternion [qx, qy, qz, qw] (norm within 1e-3 of 1; renormalised)'
    DepthImage:
      type: object
      additionalProperties: false
      required: [encoding, data]
      description: 'Exactly the camera''s width × height pixels, row-major'
      properties:
        encoding:
          type: string
          enum: [png16_mm, u16_mm, f32_m]
          description: 'png16_mm (16-bit grey PNG, millimetres, 0 = no reading), u16_mm (raw little-endian u16 mm), f32_m (raw little-endian f32 metres)'
        data: { type: string, contentEncoding: base64, description: 'Base64 (standard alphabet, padding optional); bytes that do not decode are a 400' }
    RgbImage:
      type: object
      additionalProperties: false
      required: [encoding, data]
      description: 'Exactly the camera''s width × height pixels, row-major'
      properties:
        encoding:
          type: string
          enum: [jpeg, png, rgb8]
          description: 'jpeg, png (8-bit RGB or grey), rgb8 (raw interleaved R, G, B bytes)'
        data: { type: string, contentEncoding: base64, description: 'Base64 (standard alphabet, padding optional); bytes that do not decode are a 400' }
    Mask:
      type: object
      additionalProperties: false
      required: [size, counts]
      description: COCO uncompressed run-length encoding (column-major, first count is zeros), as pycocotools.
      properties:
        size:
          type: array
          items: { type: integer, minimum: 0, maximum: 4294967295 }
          minItems: 2
          maxItems: 2
          description: '[height, width], equal to the camera'
        counts:
          type: array
          items: { type: integer, minimum: 0, maximum: 4294967295 }
    Detection:
      type: object
      additionalProperties: false
      required: [label, score]
      description: At least one of bbox or mask.
      anyOf:
        - required: [bbox]
        - required: [mask]
      properties:
        label: { type: string, minLength: 1, description: 'Not blank, no control characters, at most perception.max_label_len (64 by default) characters once trimmed' }
        score: { type: number, minimum: 0, maximum: 1 }
        bbox:
          type: array
          items: { type: number }
          minItems: 4
          maxItems: 4
          description: '[x0, y0, x1, y1] pixels; a box wholly outside the image is a 422'
        mask: { $ref: '#/components/schemas/Mask' }
    Frame:
      type: object
      additionalProperties: false
      required: [seq, timestamp_s, pose, depth]
      properties:
        seq: { type: integer, minimum: 0, maximum: 18446744073709551615, description: Strictly increasing per session }
        timestamp_s: { type: number, minimum: 0 }
        pose: { $ref: '#/components/schemas/Pose' }
        depth: { $ref: '#/components/schemas/DepthImage' }
        rgb: { $ref: '#/components/schemas/RgbImage' }
        detections:
          type: array
          description: At most perception.max_detections (256 by default)
          items: { $ref: '#/components/schemas/Detection' }
      examples:
        # A 4 × 4 f32_m depth image, every pixel 2 m: a wall ahead of a camera looking
        # along +x, for a session opened with the CreateSessionRequest example.
        - seq: 1
          timestamp_s: 0
          pose: { position: [0, 0, 0.88], orientation: [-0.5, 0.5, -0.5, 0.5] }
          depth: { encoding: f32_m, data: AAAAQAAAAEAAAABAAAAAQAAAAEAAAABAAAAAQAAAAEAAAABAAAAAQAAAAEAAAABAAAAAQAAAAEAAAABAAAAAQA== }
          detections:
            - { label: bed, score: 0.9, bbox: [1, 1, 3, 3] }
    Mode:
      type: string
      enum: [look_around, explore, verify, approach, done]
    Point2:
      type: array
      items: { type: number }
      minItems: 2
      maxItems: 2
      description: 'World [x, y] metres'
    Target:
      type: object
      required: [kind, reason]
      properties:
        kind: { type: string, enum: [frontier, object, none] }
        frontier_id: { type: integer }
        node_id: { type: string }
        position: { $ref: '#/components/schemas/Point2' }
        distance_m: { type: number, description: Geodesic distance from the agent }
        score: { type: number }
        reason: { type: string }
    SubgraphExplanation:
      type: object
      required: [center, nodes, edges, distance_m, reason, steps, provenance]
      properties:
        center: { type: string }
        nodes: { type: array, items: { type: string } }
        edges: { type: array, items: { type: string } }
        distance_m: { type: number }
        reason: { type: string }
        steps:
          type: array
          description: The chain of thought's questions and answers, in order (the four steps of the paper's chain)
          items: { $ref: '#/components/schemas/ReasoningStep' }
        provenance: { type: string, enum: [llm, rule], description: 'Who answered the chain of thought; rule also while the embedded reasoner stands in for an LLM answer not back yet' }
    ReasoningStep:
      type: object
      required: [question, answer]
      properties:
        question: { type: string }
        answer: { type: string }
    Explanation:
      type: object
      required: [summary, subgraphs]
      properties:
        summary: { type: string, examples: ['nearest frontier, 3.2 m'] }
        subgraphs:
          type: array
          items: { $ref: '#/components/schemas/SubgraphExplanation' }
    GoalCandidate:
      type: object
      required: [node_id, label, credibility, threshold, observations, position, distance_m]
      properties:
        node_id: { type: string }
        label: { type: string }
        credibility: { type: number }
        threshold: { type: number }
        observations: { type: integer }
        position: { $ref: '#/components/schemas/Point2' }
        distance_m: { type: number, description: Top-down distance from the agent to the object footprint }
    GoalRejection:
      type: object
      description: A goal candidate the navigator gave up on at this frame
      required: [node_id, label, position, reason, cause]
      properties:
        node_id: { type: string }
        label: { type: string }
        position: { $ref: '#/components/schemas/Point2' }
        reason: { type: string }
        cause: { type: string, enum: [verification, unreachable], description: 'verification: the evidence did not make it credible (re-perception, sightings, misses where it should have been seen); unreachable: the approach made no progress' }
    Timings:
      type: object
      required: [decode, map, graph, reason, plan, total]
      description: Milliseconds per stage
      properties:
        decode: { type: number }
        map: { type: number }
        graph: { type: number, description: Scene-graph fusion }
        reason: { type: number, description: 'Landing reasoner answers and scoring subgraphs, including any wait for the LLM (bounded by llm.decision_deadline_ms unless the session set sync_llm)' }
        plan: { type: number }
        total: { type: number }
    Decision:
      type: object
      required: [seq, step, action, waypoint, path, mode, target, explanation, frontiers, timings_ms]
      properties:
        seq: { type: integer }
        step: { type: integer }
        action: { type: string, enum: [move_forward, turn_left, turn_right, stop] }
        waypoint:
          oneOf:
            - $ref: '#/components/schemas/Point2'
            - type: 'null'
        path:
          type: array
          items: { $ref: '#/components/schemas/Point2' }
        mode: { $ref: '#/components/schemas/Mode' }
        target: { $ref: '#/components/schemas/Target' }
        explanation: { $ref: '#/components/schemas/Explanation' }
        goal_candidate: { $ref: '#/components/schemas/GoalCandidate' }
        goal_rejections:
          type: array
          description: Candidates given up at this frame; absent when none
          items: { $ref: '#/components/schemas/GoalRejection' }
        frontiers:
          type: array
          items: { $ref: '#/components/schemas/FrontierInfo' }
        timings_ms: { $ref: '#/components/schemas/Timings' }
    Vec3:
      type: array
      items: { type: number }
      minItems: 3
      maxItems: 3
    GraphNode:
      type: object
      required: [id, kind, label, confidence, position, bbox]
      properties:
        id: { type: string }
        kind: { type: string, enum: [object, group, room] }
        label: { type: string }
        confidence: { type: number }
        position: { $ref: '#/components/schemas/Vec3' }
        bbox:
          type: object
          required: [min, max]
          properties:
            min: { $ref: '#/components/schemas/Vec3' }
            max: { $ref: '#/components/schemas/Vec3' }
        observations: { type: integer, description: 'Objects only: frames the object was seen in' }
        label_histogram:
          type: array
          description: 'Objects only: detected labels and their counts, most frequent first'
          items:
            type: object
            required: [label, count]
            properties:
              label: { type: string }
              count: { type: integer }
    GraphEdge:
      type: object
      required: [source, target, kind, relation, range, provenance]
      properties:
        source: { type: string }
        target: { type: string }
        kind: { type: string, enum: [affiliation, spatial, functional] }
        relation: { type: string }
        range: { type: string, enum: [short, long] }
        provenance: { type: string, enum: [llm, vlm, geometry, rule] }
    SceneGraph:
      type: object
      required: [session_id, version, nodes, edges]
      properties:
        session_id: { type: string }
        version: { type: integer }
        nodes: { type: array, items: { $ref: '#/components/schemas/GraphNode' } }
        edges: { type: array, items: { $ref: '#/components/schemas/GraphEdge' } }
    SessionEvent:
      type: object
      description: 'One server-sent event of GET /v1/sessions/{id}/events (the schema describes each event, OpenAPI 3.1 style); `data` is one line of JSON'
      required: [event, data]
      properties:
        event: { type: string, enum: [session, decision, graph, lagged, closed] }
        data:
          type: string
          contentMediaType: application/json
          description: 'session: a Session; decision: a Decision; graph: {version, nodes, edges}; lagged: {missed}; closed: {reason}'
    Health:
      type: object
      required: [status, sessions, storage]
      properties:
        status: { type: string }
        sessions: { type: integer }
        storage:
          type: string
          enum: [sqlite, postgres, none]
          description: The store behind the sessions (`none`, memory only, lost on restart).
