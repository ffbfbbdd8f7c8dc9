openapi: 3.1.0
info:
  title: teachd
  summary: 'Teacher-as-a-service: report trial outcomes, get the next level.'
  description: 'Errors are RFC 9457 problem details (application/problem+json). Every /v1 call needs `Authorization: Bearer
    <key>`.'
  version: 0.1.0
paths:
  /v1/students/{student_id}:
    put:
      tags:
      - students
      summary: Put Student
      description: 'Create the student, or confirm it: the same body again is a no-op (200), another body is 409. In a `cohort`:

        the cohort''s config applies, and the student starts from the cohort''s current prior (`prior_version`).'
      operationId: put_student
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/StudentCreate'
      responses:
        '200':
          description: 'already there with the same body: nothing changed'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/StudentPublic'
        '201':
          description: created
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/StudentPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: &id001
                $ref: '#/components/schemas/Problem'
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
    get:
      tags:
      - students
      summary: Get Student
      description: The student, its config (every default explicit) and its current assignment.
      operationId: get_student
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/StudentPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students/{student_id}/engine:
    get:
      tags:
      - students
      summary: Get Engine
      description: 'The student''s config and engine state, for a client that runs the same engine itself while the daemon
        is

        unreachable (a rig''s local engine): decisions are a pure function of these and the trials that follow.'
      operationId: get_engine
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/EngineSnapshot'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students:
    get:
      tags:
      - students
      summary: List Students
      description: 'The tenant''s students, by id. A page ends at `limit` students or when it carries about the server''s
        page

        budget (TEACHD_MAX_PAGE_BYTES), whichever comes first; `next_after` continues.'
      operationId: list_students
      parameters:
      - name: after
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          - type: 'null'
          description: last student_id of the previous page
          title: After
        description: last student_id of the previous page
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 1000
          minimum: 1
          description: items per page, 1 to 1000
          default: 100
          title: Limit
        description: items per page, 1 to 1000
      - name: archived
        in: query
        required: false
        schema:
          type: boolean
          description: include archived students
          default: false
          title: Archived
        description: include archived students
      - name: cohort
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          - type: 'null'
          description: only the students of this cohort
          title: Cohort
        description: only the students of this cohort
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/StudentList'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students/{student_id}/archive:
    post:
      tags:
      - students
      summary: Archive Student
      description: 'Archive the student: its data stays readable; it takes no more trials; its id is not reused. Idempotent:

        archiving an archived student answers it as it is.'
      operationId: archive_student
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/StudentPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students/{student_id}/unarchive:
    post:
      tags:
      - students
      summary: Unarchive Student
      description: 'Undo an archive: the student takes trials again, its data as it was; `last_archived_at` and

        `unarchived_at` record both. Idempotent: unarchiving a student that is not archived answers it as it is.'
      operationId: unarchive_student
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/StudentPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/cohorts/{cohort_id}:
    put:
      tags:
      - cohorts
      summary: Put Cohort
      description: 'Create the cohort, or confirm it: the same body again is a no-op (200), another body is 409. Then create
        its

        students with `PUT /v1/students/{id}` and `"cohort": "<this id>"`.'
      operationId: put_cohort
      parameters:
      - name: cohort_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Cohort Id
        description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/CohortCreate'
      responses:
        '200':
          description: 'already there with the same body: nothing changed'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CohortPublic'
        '201':
          description: created
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CohortPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
    get:
      tags:
      - cohorts
      summary: Get Cohort
      description: 'The cohort: its shared config (every default explicit), its students counted, its prior''s version.'
      operationId: get_cohort
      parameters:
      - name: cohort_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Cohort Id
        description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CohortPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/cohorts:
    get:
      tags:
      - cohorts
      summary: List Cohorts
      description: 'The tenant''s cohorts, by id; `next_after` continues. Their students: `GET /v1/students?cohort=ID`.'
      operationId: list_cohorts
      parameters:
      - name: after
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          - type: 'null'
          description: last cohort_id of the previous page
          title: After
        description: last cohort_id of the previous page
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 1000
          minimum: 1
          description: items per page, 1 to 1000
          default: 100
          title: Limit
        description: items per page, 1 to 1000
      - name: archived
        in: query
        required: false
        schema:
          type: boolean
          description: include archived cohorts
          default: false
          title: Archived
        description: include archived cohorts
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CohortList'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/cohorts/{cohort_id}/archive:
    post:
      tags:
      - cohorts
      summary: Archive Cohort
      description: 'Archive the cohort: it takes no new students; its students, their trials and its prior stay as they are

        (its prior can still be fit). Idempotent.'
      operationId: archive_cohort
      parameters:
      - name: cohort_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Cohort Id
        description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CohortPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/cohorts/{cohort_id}/unarchive:
    post:
      tags:
      - cohorts
      summary: Unarchive Cohort
      description: 'Undo an archive: the cohort takes new students again. Idempotent.'
      operationId: unarchive_cohort
      parameters:
      - name: cohort_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Cohort Id
        description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CohortPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/cohorts/{cohort_id}/prior:
    get:
      tags:
      - cohorts
      summary: Get Cohort Prior
      description: 'The cohort''s current prior (what new students start from), summarised per parameter in natural units,
        the

        students it was fit on, and every version before it.'
      operationId: get_cohort_prior
      parameters:
      - name: cohort_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Cohort Id
        description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PriorPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/cohorts/{cohort_id}/prior/fit:
    post:
      tags:
      - cohorts
      summary: Fit Cohort Prior
      description: 'Fit the prior now on the cohort''s finished students (graduated or archived) and store it as the next

        version: students created from now on start from it; those created before keep theirs. 409 with fewer than

        two finished students (`too-few-finished`), or for a teacher with no belief to learn a prior for

        (`no-belief`).'
      operationId: fit_cohort_prior
      parameters:
      - name: cohort_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Cohort Id
        description: 'the client''s id of the cohort: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PriorVersionPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students/{student_id}/trials:
    get:
      tags:
      - trials
      summary: List Trials
      description: 'The transcript, oldest first. A page ends at `limit` trials or when it carries about the server''s page

        budget (TEACHD_MAX_PAGE_BYTES), whichever comes first; `next_after` continues.


        The exports (jsonl, csv, parquet) have a column each for `student_id`, `seq` (the position in the

        transcript), `session_id`, `trial_index` (the position among the student''s trials of the same session,

        from 1; the trials without a session count as one, so there it equals `seq`), the outcome and the

        `verdict`; `params` is one JSON text column.'
      operationId: list_trials
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      - name: after
        in: query
        required: false
        schema:
          type: integer
          maximum: 2147483647
          minimum: 0
          description: last seq of the previous page
          default: 0
          title: After
        description: last seq of the previous page
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 1000
          minimum: 1
          description: items per page, 1 to 1000
          default: 100
          title: Limit
        description: items per page, 1 to 1000
      - name: format
        in: query
        required: false
        schema:
          enum:
          - json
          - jsonl
          - csv
          - parquet
          type: string
          description: 'json: one page; jsonl, csv or parquet (needs pyarrow on the server): every trial after `after`, streamed'
          default: json
          title: Format
        description: 'json: one page; jsonl, csv or parquet (needs pyarrow on the server): every trial after `after`, streamed'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TrialList'
            application/x-ndjson:
              schema:
                type: string
              description: one JSON object per line
            text/csv:
              schema:
                type: string
              description: a header row, then one row each
            application/vnd.apache.parquet:
              schema:
                type: string
                format: binary
              description: Parquet, a row group per page (needs pyarrow on the server)
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
    post:
      tags:
      - trials
      summary: Post Trials
      description: 'Append trials in order. A trial id already stored is acknowledged and not applied again (the same id with

        another body is 409, and nothing of the batch is written). Answers with the assignment in force after them

        and, per trial, its verdict and (when it did not count) the reason in words; `decision_pending` when the

        teacher had not decided within the server''s wait budget (the verdicts are null then; GET

        .../assignment?wait=S picks the decision up, GET .../trials the verdicts). The body is JSON, sent with

        `Content-Type: application/json` (else 415).'
      operationId: post_trials
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          title: Student Id
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/TrialBatch'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TrialsPostedPublic'
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students/{student_id}/assignment:
    get:
      tags:
      - decisions
      summary: Get Assignment
      description: 'The level to run next, the decision that set it, and what it rested on; `decision_pending` while trials

        await the teacher.'
      operationId: get_assignment
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      - name: wait
        in: query
        required: false
        schema:
          type: number
          maximum: 60.0
          minimum: 0
          description: 'seconds to wait for a pending decision (trials stored but not yet judged) before answering; 0: answer
            at once'
          default: 0
          title: Wait
        description: 'seconds to wait for a pending decision (trials stored but not yet judged) before answering; 0: answer
          at once'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AssignmentPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students/{student_id}/override:
    post:
      tags:
      - decisions
      summary: Post Override
      description: 'A trainer sets the level (continuous curricula: or the difficulty, taken at its grid level), with a reason.

        Recorded as a decision; the teacher continues from it; outcomes pending on the old level are dropped. A

        repeated override_id is applied once.'
      operationId: post_override
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/OverrideCreate'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AssignmentPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students/{student_id}/block-end:
    post:
      tags:
      - decisions
      summary: Post Block End
      description: 'The end of a block (an RL rollout, a session): the teacher decides now on the counted outcomes pending,

        even fewer than decide_every; the decision''s reason is "block end". None pending: nothing changes. Trials

        may carry the mark instead (`block_end` on POST .../trials). A repeated block_end_id is applied once.'
      operationId: post_block_end
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/BlockEndCreate'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AssignmentPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students/{student_id}/decisions:
    get:
      tags:
      - decisions
      summary: List Decisions
      description: 'Every decision in force, oldest first: 0 is the first assignment. A void''s superseded decisions are kept,

        and listed with `?superseded=true`.'
      operationId: list_decisions
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      - name: after
        in: query
        required: false
        schema:
          anyOf:
          - type: integer
            maximum: 2147483647
            minimum: 0
          - type: 'null'
          description: last seq of the previous page; omit to start at decision 0
          title: After
        description: last seq of the previous page; omit to start at decision 0
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 1000
          minimum: 1
          description: items per page, 1 to 1000
          default: 100
          title: Limit
        description: items per page, 1 to 1000
      - name: format
        in: query
        required: false
        schema:
          enum:
          - json
          - jsonl
          - csv
          type: string
          description: 'json: one page; jsonl or csv: every decision after `after`, streamed'
          default: json
          title: Format
        description: 'json: one page; jsonl or csv: every decision after `after`, streamed'
      - name: superseded
        in: query
        required: false
        schema:
          type: boolean
          description: include the decisions a void superseded, marked, in the order stored; `after` is then the `next_after`
            of that order, not a seq
          default: false
          title: Superseded
        description: include the decisions a void superseded, marked, in the order stored; `after` is then the `next_after`
          of that order, not a seq
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DecisionList'
            application/x-ndjson:
              schema:
                type: string
              description: one JSON object per line
            text/csv:
              schema:
                type: string
              description: a header row, then one row each
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students/{student_id}/trials/{trial_id}/void:
    post:
      tags:
      - corrections
      summary: Void Trial
      description: 'Void a wrongly entered trial: it stays in the transcript, marked (when, by whom, why; verdict `voided`),

        and no longer counts. The decisions after it are recomputed by replaying the corrected transcript; those they

        replace are kept, marked superseded (`GET .../decisions?superseded=true`). The same void again (same reason)

        answers the same; another reason for a voided trial is 409. Unknown trial: 404; archived student: 409.'
      operationId: void_trial
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      - name: trial_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the trial: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Trial Id
        description: 'the client''s id of the trial: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/VoidCreate'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/VoidedPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '400':
          description: the body is not parseable
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '409':
          description: contradicts what is stored
          content:
            application/problem+json:
              schema: *id001
        '413':
          description: the body is too large
          content:
            application/problem+json:
              schema: *id001
        '415':
          description: 'the body is not sent as UTF-8 JSON: send it with Content-Type: application/json'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/students/{student_id}/sessions:
    get:
      tags:
      - exports
      summary: List Sessions
      description: 'Per session of the student''s trials (their `session_id`): trials, successes, failures, omissions,

        aborts (a voided trial is among the trials and in none of these), the trials counted and their success

        rate, the off-level trials, the level range, the decisions in force made after them (and the decrements

        among them), the overrides, the first and last trial time, the rigs.'
      operationId: list_sessions
      parameters:
      - name: student_id
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
            a letter or digit)'
          title: Student Id
        description: 'the client''s id of the student: 1-128 characters: letters, digits and . _ : @ ~ + = - (starting with
          a letter or digit)'
      - name: format
        in: query
        required: false
        schema:
          enum:
          - json
          - csv
          type: string
          description: json or csv
          default: json
          title: Format
        description: json or csv
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SessionList'
            text/csv:
              schema:
                type: string
              description: a header row, then one row each
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '404':
          description: no such student (or cohort) for this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/trials:
    get:
      tags:
      - exports
      summary: Export Trials
      description: 'Every trial of the tenant''s students (archived ones too), in the order they were stored, one row each

        with `student_id`, `session_id` and `trial_index` (see GET .../trials); streamed page by page within the

        server''s page budget (TEACHD_MAX_PAGE_BYTES). `cursor` increases down the export: pass the last one as

        `since` to fetch only what came after. On PostgreSQL with several writers, a trial whose write was still

        committing when an export ran can carry a lower cursor than the last one read: a reader that polls and

        must miss none passes a time a few seconds before its previous poll instead, and drops the rows it has by

        (`student_id`, `seq`).'
      operationId: export_trials
      parameters:
      - name: since
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            pattern: ^(\d{1,18}|\d{4}-\d{2}-\d{2}([T ]\d{2}:\d{2}(:\d{2}(\.\d{1,6})?)?(Z|[+-]\d{2}:?\d{2})?)?)$
          - type: 'null'
          description: 'where to start: a `cursor` (the last row''s of an earlier export: the trials stored after it), or
            an ISO 8601 time (the trials received then or later; without a zone, UTC); omit for every trial'
          title: Since
        description: 'where to start: a `cursor` (the last row''s of an earlier export: the trials stored after it), or an
          ISO 8601 time (the trials received then or later; without a zone, UTC); omit for every trial'
      - name: format
        in: query
        required: false
        schema:
          enum:
          - jsonl
          - csv
          - parquet
          type: string
          description: jsonl, csv, or parquet (needs pyarrow on the server)
          default: jsonl
          title: Format
        description: jsonl, csv, or parquet (needs pyarrow on the server)
      responses:
        '200':
          description: every trial since `since`, streamed
          content:
            application/x-ndjson:
              schema:
                type: string
              description: one JSON object per line
            text/csv:
              schema:
                type: string
              description: a header row, then one row each
            application/vnd.apache.parquet:
              schema:
                type: string
                format: binary
              description: Parquet, a row group per page (needs pyarrow on the server)
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/teachers:
    get:
      tags:
      - teachers
      summary: List Teachers
      description: 'Names to use in a student''s `teacher` and `estimator`, with their parameters; `recommended` names the

        teacher to start with per curriculum kind (docs/teachers.md).'
      operationId: list_teachers
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Catalogue'
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/roster:
    get:
      tags:
      - roster
      summary: Get Roster
      description: 'The tenant''s students (the roster) with the flags a person needs, filtered, sorted and paged as the

        dashboard''s students page shows them; with `block`, each student''s progress-grid cells.'
      operationId: get_roster
      parameters:
      - name: q
        in: query
        required: false
        schema:
          type: string
          maxLength: 200
          description: a substring of the id or a metadata value
          default: ''
          title: Q
        description: a substring of the id or a metadata value
      - name: teacher
        in: query
        required: false
        schema:
          type: string
          maxLength: 64
          default: ''
          title: Teacher
      - name: cohort
        in: query
        required: false
        schema:
          type: string
          maxLength: 128
          description: only the students of this cohort
          default: ''
          title: Cohort
        description: only the students of this cohort
      - name: tag
        in: query
        required: false
        schema:
          type: string
          maxLength: 200
          description: '`key:value`: a metadata entry'
          default: ''
          title: Tag
        description: '`key:value`: a metadata entry'
      - name: flag
        in: query
        required: false
        schema:
          type: string
          pattern: ^(idle|stuck|graduated|active)?$
          description: one of idle, stuck, graduated, active
          default: ''
          title: Flag
        description: one of idle, stuck, graduated, active
      - name: sort
        in: query
        required: false
        schema:
          type: string
          pattern: ^(id|progress|level|trials|last_trial|success|teacher)$
          default: id
          title: Sort
      - name: desc
        in: query
        required: false
        schema:
          type: boolean
          default: false
          title: Desc
      - name: offset
        in: query
        required: false
        schema:
          type: integer
          maximum: 10000000
          minimum: 0
          default: 0
          title: Offset
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 500
          minimum: 1
          default: 50
          title: Limit
      - name: block
        in: query
        required: false
        schema:
          type: integer
          maximum: 100000
          minimum: 0
          description: 'trials per progress-grid cell; 0: no cells'
          default: 0
          title: Block
        description: 'trials per progress-grid cell; 0: no cells'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RosterPublic'
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/activity:
    get:
      tags:
      - roster
      summary: Get Activity
      description: A cheap summary of the tenant that changes whenever a trial, decision or student does.
      operationId: get_activity
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ActivityPublic'
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /v1/compare:
    get:
      tags:
      - roster
      summary: Get Compare
      description: 'Trials to each level: of each student named, then of each cohort (`cohorts`), then of each group of students

        by `by`. None of them: no items.'
      operationId: get_compare
      parameters:
      - name: student
        in: query
        required: false
        schema:
          type: array
          items:
            type: string
          maxItems: 50
          description: student ids (at most 50); an id of no student of this tenant is 404
          default: []
          title: Student
        description: student ids (at most 50); an id of no student of this tenant is 404
      - name: cohorts
        in: query
        required: false
        schema:
          type: boolean
          description: also a line per cohort, the median of its students
          default: false
          title: Cohorts
        description: also a line per cohort, the median of its students
      - name: by
        in: query
        required: false
        schema:
          type: string
          maxLength: 64
          description: 'a metadata key (a rig, a line): also a line per value of it, the median of its students'
          default: ''
          title: By
        description: 'a metadata key (a rig, a line): also a line per value of it, the median of its students'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CompareList'
        '404':
          description: a student id of no student of this key's tenant
          content:
            application/problem+json:
              schema: *id001
        '422':
          description: 'invalid input: the problem''s errors name each field'
          content:
            application/problem+json:
              schema: *id001
        '401':
          description: no key, or an unknown or revoked one
          content:
            application/problem+json:
              schema: *id001
        '403':
          description: 'the key''s scope does not allow this (code insufficient-scope): read < write < admin'
          content:
            application/problem+json:
              schema: *id001
        '503':
          description: 'database trouble, retry after Retry-After: code database-unavailable (busy, locked or unreachable:
            nothing was written) or outcome-unknown (the connection failed during a write, which may be stored: retry with
            the same trial ids)'
          content:
            application/problem+json:
              schema: *id001
      security:
      - bearer: []
  /livez:
    get:
      tags:
      - health
      summary: Livez
      description: The process is up and serving (says nothing of the database).
      operationId: livez
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /readyz:
    get:
      tags:
      - health
      summary: Readyz
      description: 'Ready for traffic: the database answers and its schema is this version''s.'
      operationId: readyz
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
        '503':
          description: the database is unreachable or its schema is not this teachd's
          content:
            application/problem+json:
              schema: *id001
  /metrics:
    get:
      tags:
      - health
      summary: Prometheus Metrics
      description: Request counts and latencies, trials, decisions, engine and lock times (loopback, or TEACHD_METRICS_TOKEN).
      operationId: metrics
      responses:
        '200':
          description: Prometheus text exposition
          content:
            application/json:
              schema: {}
            text/plain:
              schema:
                type: string
        '403':
          description: the client is not on loopback and sent no valid metrics token (code metrics-restricted)
          content:
            application/problem+json:
              schema: *id001
components:
  schemas:
    ActivityPublic:
      properties:
        students:
          type: integer
          title: Students
        trials:
          type: integer
          title: Trials
        token:
          type: string
          title: Token
          description: equal while nothing changed
      type: object
      required:
      - students
      - trials
      - token
      title: ActivityPublic
      description: 'Changes whenever anything of the tenant changes: a page polls it and redraws when it does.'
    AssignmentPublic:
      description: What the student should be given next, and why.
      properties:
        level:
          description: the level to run next (1-based)
          title: Level
          type: integer
        decision:
          description: 'how the level was reached: init (the first assignment), increment, stay, decrement, graduate, or override
            (a trainer''s)'
          enum:
          - init
          - increment
          - stay
          - decrement
          - graduate
          - override
          title: Decision
          type: string
        previous_level:
          title: Previous Level
          type: integer
        estimate:
          additionalProperties: true
          description: 'what the decision rested on: the success-rate estimate, the tree branch, the belief summary (teacher-specific)'
          title: Estimate
          type: object
        seq:
          description: 'decision number: 0 is the first assignment, +1 per decision'
          title: Seq
          type: integer
        graduated:
          description: the teacher judged the final level mastered (stays true)
          title: Graduated
          type: boolean
        trial_count:
          description: trials in the transcript when the decision was made
          title: Trial Count
          type: integer
        reason:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          description: an override's reason
          title: Reason
        difficulty:
          anyOf:
          - type: number
          - type: 'null'
          default: null
          description: 'continuous curricula: the difficulty of level'
          title: Difficulty
        increment:
          anyOf:
          - type: number
          - type: 'null'
          default: null
          description: 'continuous curricula: the current increment'
          title: Increment
        decision_pending:
          default: false
          description: 'trials are stored that the teacher has not judged yet: a newer decision may follow (GET .../assignment?wait=S
            waits for it)'
          title: Decision Pending
          type: boolean
        params:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          default: null
          description: the task parameters to run level with, from the curriculum's params (the student's config); null when
            it gives none
          title: Params
        applies:
          description: 'when a new assignment applies on the rig: `next_trial` (default): from the next trial the rig starts;
            `now`: at once, the trial under way included (a rig that can change its task mid-trial); `next_session`: at the
            start of the next session, the rest of this one stays at the level it started with (its trials are recorded off-level
            and not counted) (the student''s config)'
          enum:
          - now
          - next_trial
          - next_session
          title: Applies
          type: string
      required:
      - level
      - decision
      - previous_level
      - estimate
      - seq
      - graduated
      - trial_count
      - applies
      title: AssignmentPublic
      type: object
    BlockEndCreate:
      properties:
        block_end_id:
          anyOf:
          - type: string
            pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
            description: '1-128 characters: letters, digits and . _ : @ ~ + = - (starting with a letter or digit)'
          - type: 'null'
          title: Block End Id
          description: 'the client''s id of this mark: a retry with the same id is applied once (ids are shared with overrides'')'
      additionalProperties: false
      type: object
      title: BlockEndCreate
      description: 'A client marks the end of a block (an RL rollout, a session): the teacher decides now.'
    Catalogue:
      properties:
        teachers:
          items:
            $ref: '#/components/schemas/TeacherInfo'
          type: array
          title: Teachers
        estimators:
          items:
            $ref: '#/components/schemas/EstimatorInfo'
          type: array
          title: Estimators
        recommended:
          additionalProperties:
            type: string
          type: object
          title: Recommended
          description: 'per curriculum kind (discrete, continuous), the teacher to start with: the one that trained the measured
            students in the fewest trials; see each teacher''s use_when for the trade-offs (compute per decision)'
      type: object
      required:
      - teachers
      - estimators
      - recommended
      title: Catalogue
    CellPublic:
      properties:
        first:
          type: integer
          title: First
          description: its first trial (seq)
        last:
          type: integer
          title: Last
          description: its last trial (seq); a session's trials may be interleaved with another's
        level:
          type: integer
          title: Level
          description: the level most of its trials ran at
        assigned:
          type: integer
          title: Assigned
          description: the level assigned at its end
        decrement:
          type: boolean
          title: Decrement
          description: a decrement was made after one of its trials
        override:
          type: boolean
          title: Override
          description: an override was made after one of its trials
        session_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Session Id
          description: 'the session''s id; null: a block of trials, or the trials sent without a session beside sessions'
      type: object
      required:
      - first
      - last
      - level
      - assigned
      - decrement
      - override
      title: CellPublic
      description: 'A session of the student''s trials, or (a student whose trials carry no `session_id`) a block of `block`

        trials.'
    CohortCreate:
      properties:
        curriculum:
          oneOf:
          - $ref: '#/components/schemas/DiscreteCurriculum'
          - $ref: '#/components/schemas/ContinuousCurriculum'
          title: Curriculum
          discriminator:
            propertyName: kind
            mapping:
              continuous: '#/components/schemas/ContinuousCurriculum'
              discrete: '#/components/schemas/DiscreteCurriculum'
        teacher:
          $ref: '#/components/schemas/TeacherSpec'
          description: 'its students'' teacher; a learned prior needs one with a belief (pomcp, pomcp-robust); leave `params.prior`
            out: the cohort learns it'
        estimator:
          anyOf:
          - $ref: '#/components/schemas/EstimatorSpec'
          - type: 'null'
          description: 'for teachers that take one; null: its default'
        decide_every:
          type: integer
          maximum: 1000.0
          minimum: 1.0
          title: Decide Every
          description: counted trials per decision
          default: 3
        count_omission:
          type: boolean
          title: Count Omission
          description: count an omission as a failure (else record it only)
          default: false
        count_abort:
          type: boolean
          title: Count Abort
          description: count an abort as a failure (else record it only)
          default: false
        count_late:
          type: boolean
          title: Count Late
          description: 'keep the outcome of a trial run at the level assigned one decision earlier (an RL env or a rig that
            had not yet switched) as evidence about that level, verdict late, instead of off_level: at most decide_every per
            decision, taken in at the teacher''s next step. For vectorised RL and rigs that lag a trial behind; teachers with
            an estimator or a belief only (GET /v1/teachers: takes_late)'
          default: false
        applies:
          type: string
          enum:
          - now
          - next_trial
          - next_session
          title: Applies
          description: 'when a new assignment applies on the rig: `next_trial` (default): from the next trial the rig starts;
            `now`: at once, the trial under way included (a rig that can change its task mid-trial); `next_session`: at the
            start of the next session, the rest of this one stays at the level it started with (its trials are recorded off-level
            and not counted)'
          default: next_trial
        refit_every:
          type: integer
          maximum: 100000.0
          minimum: 0.0
          title: Refit Every
          description: 'refit the prior after every this many newly finished students (graduated, or archived); 0: only when
            asked (POST .../prior/fit)'
          default: 5
        metadata:
          additionalProperties: true
          type: object
          title: Metadata
          description: free JSON object, stored verbatim
      additionalProperties: false
      type: object
      required:
      - curriculum
      - teacher
      title: CohortCreate
      description: 'PUT body: what the cohort''s students share, and when its prior is refit. Repeating the same body is a
        no-op;

        another body for an existing id is 409.'
      examples:
      - curriculum:
          kind: discrete
          levels: 5
        decide_every: 3
        metadata:
          line: c12
          species: mouse
        refit_every: 5
        teacher:
          name: pomcp
          params: {}
    CohortList:
      properties:
        items:
          items:
            $ref: '#/components/schemas/CohortPublic'
          type: array
          title: Items
        count:
          type: integer
          title: Count
          description: cohorts matching, in all
        next_after:
          anyOf:
          - type: string
          - type: 'null'
          title: Next After
          description: pass as ?after= for the next page; null on the last page
      type: object
      required:
      - items
      - count
      title: CohortList
    CohortPublic:
      properties:
        cohort_id:
          type: string
          title: Cohort Id
        curriculum:
          oneOf:
          - $ref: '#/components/schemas/DiscreteCurriculum'
          - $ref: '#/components/schemas/ContinuousCurriculum'
          title: Curriculum
          discriminator:
            propertyName: kind
            mapping:
              continuous: '#/components/schemas/ContinuousCurriculum'
              discrete: '#/components/schemas/DiscreteCurriculum'
        teacher:
          $ref: '#/components/schemas/TeacherSpec'
          description: with every parameter explicit
        estimator:
          anyOf:
          - $ref: '#/components/schemas/EstimatorSpec'
          - type: 'null'
        decide_every:
          type: integer
          title: Decide Every
        count_omission:
          type: boolean
          title: Count Omission
        count_abort:
          type: boolean
          title: Count Abort
        count_late:
          type: boolean
          title: Count Late
          default: false
        applies:
          type: string
          enum:
          - now
          - next_trial
          - next_session
          title: Applies
          description: 'when a new assignment applies on the rig: `next_trial` (default): from the next trial the rig starts;
            `now`: at once, the trial under way included (a rig that can change its task mid-trial); `next_session`: at the
            start of the next session, the rest of this one stays at the level it started with (its trials are recorded off-level
            and not counted)'
        refit_every:
          type: integer
          title: Refit Every
        metadata:
          additionalProperties: true
          type: object
          title: Metadata
        created_at:
          type: string
          format: date-time
          title: Created At
        archived:
          type: boolean
          title: Archived
        archived_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Archived At
        unarchived_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Unarchived At
        students:
          type: integer
          title: Students
          description: its students, archived ones included
        finished:
          type: integer
          title: Finished
          description: 'of them, those graduated or archived: what a fit takes'
        prior_version:
          anyOf:
          - type: integer
          - type: 'null'
          title: Prior Version
          description: 'the current prior''s version; null: never fit (new students start from the teacher''s flat prior)'
      type: object
      required:
      - cohort_id
      - curriculum
      - teacher
      - estimator
      - decide_every
      - count_omission
      - count_abort
      - applies
      - refit_every
      - metadata
      - created_at
      - archived
      - archived_at
      - unarchived_at
      - students
      - finished
      - prior_version
      title: CohortPublic
    CompareList:
      properties:
        items:
          items:
            $ref: '#/components/schemas/ComparedPublic'
          type: array
          title: Items
      type: object
      required:
      - items
      title: CompareList
    ComparedPublic:
      properties:
        name:
          type: string
          title: Name
          description: 'the student''s id, or the group''s `key: value`'
        group:
          type: boolean
          title: Group
          description: a group of students (`by`), not one
        students:
          type: integer
          title: Students
          description: 1, or the students of the group
        trials_to_level:
          additionalProperties:
            type: integer
          type: object
          title: Trials To Level
          description: 'level -> trials after which it was first assigned (a group''s: the median over its students that reached
            the level)'
        levels:
          anyOf:
          - type: integer
          - type: 'null'
          title: Levels
        graduated:
          type: boolean
          title: Graduated
          description: 'a group''s: every one of its students'
      type: object
      required:
      - name
      - group
      - students
      - trials_to_level
      - levels
      - graduated
      title: ComparedPublic
    ContinuousCurriculum:
      properties:
        kind:
          type: string
          const: continuous
          title: Kind
        low:
          type: number
          title: Low
          description: difficulty below the first grid point
          default: 0.0
        high:
          type: number
          title: High
          description: target difficulty (the final task)
        resolution:
          type: number
          exclusiveMinimum: 0.0
          title: Resolution
          description: grid spacing of the difficulty (thesis Delta x)
          default: 0.01
        start:
          anyOf:
          - type: number
          - type: 'null'
          title: Start
          description: first difficulty; default low + increment
        increment:
          type: number
          exclusiveMinimum: 0.0
          title: Increment
          description: initial increment of the difficulty
          default: 1.0
      additionalProperties: false
      type: object
      required:
      - kind
      - high
      title: ContinuousCurriculum
    DecisionList:
      properties:
        items:
          items:
            $ref: '#/components/schemas/DecisionPublic'
          type: array
          title: Items
        count:
          type: integer
          title: Count
          description: decisions the student has in all
        next_after:
          anyOf:
          - type: integer
          - type: 'null'
          title: Next After
          description: pass as ?after= for the next page; null on the last page
      type: object
      required:
      - items
      - count
      title: DecisionList
    DecisionPublic:
      properties:
        seq:
          title: Seq
          type: integer
        action:
          enum:
          - init
          - increment
          - stay
          - decrement
          - graduate
          - override
          title: Action
          type: string
        level:
          title: Level
          type: integer
        previous_level:
          title: Previous Level
          type: integer
        estimate:
          additionalProperties: true
          title: Estimate
          type: object
        graduated:
          title: Graduated
          type: boolean
        trial_count:
          description: trials in the transcript when the decision was made
          title: Trial Count
          type: integer
        reason:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          title: Reason
        difficulty:
          anyOf:
          - type: number
          - type: 'null'
          default: null
          title: Difficulty
        increment:
          anyOf:
          - type: number
          - type: 'null'
          default: null
          title: Increment
        created_at:
          format: date-time
          title: Created At
          type: string
        superseded_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          default: null
          description: 'a void recomputed it away, or trials run under the assignment before it reopened it before any trial
            ran under it (its new version has the same seq); listed only with ?superseded=true; null: the decision stands'
          title: Superseded At
        superseded_by:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          description: the trial_id of the voided trial whose correction superseded it (null for a reopened decision)
          title: Superseded By
        recomputed_by:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          description: 'the trial_id of the voided trial whose correction made it (null: made as the trials came)'
          title: Recomputed By
      required:
      - seq
      - action
      - level
      - previous_level
      - estimate
      - graduated
      - trial_count
      - created_at
      title: DecisionPublic
      type: object
    DiscreteCurriculum:
      properties:
        kind:
          type: string
          const: discrete
          title: Kind
        levels:
          type: integer
          maximum: 1000.0
          minimum: 1.0
          title: Levels
          description: number of levels; level N is the target task
        params:
          anyOf:
          - items:
              additionalProperties: true
              type: object
            type: array
            maxItems: 1000
          - type: 'null'
          title: Params
          description: 'the task parameters a rig runs at each level (one JSON object per level, level 1 first: `[{"contrast":
            1.0}, {"contrast": 0.5}, ...]`), returned with the assignment as `params`; bounded as one free-JSON field'
      additionalProperties: false
      type: object
      required:
      - kind
      - levels
      title: DiscreteCurriculum
    EngineSnapshot:
      properties:
        config:
          additionalProperties: true
          type: object
          title: Config
          description: 'the student''s resolved config, as stored (every parameter explicit): the engine the daemon runs for
            it'
        state:
          additionalProperties: true
          type: object
          title: State
          description: the engine state after the first trial_count trials (JSON, format-versioned; a planner's belief is
            tens of kB)
        trial_count:
          type: integer
          title: Trial Count
          description: trials the state has judged
        appended:
          type: integer
          title: Appended
          description: trials stored; more than trial_count while a decision is pending
        version:
          type: integer
          title: Version
          description: 'the snapshot''s version: it moves with every write'
      type: object
      required:
      - config
      - state
      - trial_count
      - appended
      - version
      title: EngineSnapshot
      description: 'What a client needs to run the student''s engine itself (``teachd rig --local-engine``, through an

        outage): the stored config, the engine state after the judged trials, and how many those are.'
    EstimatorInfo:
      properties:
        name:
          type: string
          title: Name
        description:
          type: string
          title: Description
        params_schema:
          additionalProperties: true
          type: object
          title: Params Schema
          description: JSON Schema of the parameters
        defaults:
          additionalProperties: true
          type: object
          title: Defaults
      type: object
      required:
      - name
      - description
      - params_schema
      - defaults
      title: EstimatorInfo
    EstimatorSpec:
      properties:
        name:
          type: string
          maxLength: 64
          minLength: 1
          title: Name
          description: estimator name (see GET /v1/teachers)
        params:
          additionalProperties: true
          type: object
          title: Params
          description: estimator parameters
      additionalProperties: false
      type: object
      required:
      - name
      title: EstimatorSpec
    FitOnPublic:
      properties:
        student_id:
          type: string
          title: Student Id
        trials:
          anyOf:
          - type: integer
          - type: 'null'
          title: Trials
          description: 'the trials of its transcript the fit read its belief after: those up to its finish (`finished`), whatever
            it was taught since'
        finished:
          anyOf:
          - type: string
            enum:
            - graduated
            - archived
          - type: 'null'
          title: Finished
          description: 'the moment its belief was read at: `graduated`, its first graduation (the decision `decision_seq`);
            `archived`, its archive by the trainer (it never graduated before). Null: a version fit before teachd recorded
            it, which read the belief as it stood when the fit ran'
        decision_seq:
          anyOf:
          - type: integer
          - type: 'null'
          title: Decision Seq
          description: the decision in force at that moment (its graduation)
        mean:
          additionalProperties:
            type: number
          type: object
          title: Mean
          description: its posterior mean per parameter, natural units
        sd:
          additionalProperties:
            type: number
          type: object
          title: Sd
          description: its posterior sd per parameter
      type: object
      required:
      - student_id
      - mean
      - sd
      title: FitOnPublic
    Health:
      properties:
        status:
          type: string
          title: Status
        schema_revision:
          anyOf:
          - type: string
          - type: 'null'
          title: Schema Revision
      type: object
      required:
      - status
      title: Health
    OverrideCreate:
      anyOf:
      - properties:
          level:
            type: integer
            maximum: 100000.0
            minimum: 1.0
        required:
        - level
      - properties:
          difficulty:
            type: number
        required:
        - difficulty
      properties:
        level:
          anyOf:
          - type: integer
            maximum: 100000.0
            minimum: 1.0
          - type: 'null'
          title: Level
          description: the level to set (within the curriculum; on a continuous one, the grid index)
        difficulty:
          anyOf:
          - type: number
          - type: 'null'
          title: Difficulty
          description: 'continuous curricula: the difficulty to set, taken at the nearest grid level round((difficulty - low)
            / resolution) within (low, high]; with level, both must name the same grid level. Give level, difficulty or both'
        reason:
          type: string
          maxLength: 2000
          minLength: 1
          pattern: ^[^\x00-\x08\x0b\x0c\x0e-\x1f\x7f\ud800-\udfff]*$
          title: Reason
          description: why, for the record
        override_id:
          anyOf:
          - type: string
            pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
            description: '1-128 characters: letters, digits and . _ : @ ~ + = - (starting with a letter or digit)'
          - type: 'null'
          title: Override Id
          description: 'the client''s id of this override: a retry with the same id is applied once'
      additionalProperties: false
      type: object
      required:
      - reason
      title: OverrideCreate
      description: 'A trainer sets the level (or, on a continuous curriculum, the difficulty). Recorded as a decision; the

        teacher continues from it.'
      examples:
      - level: 2
        override_id: ov-2026-01-05-1
        reason: 'back one stage: a side bias since Monday'
    ParameterSummary:
      properties:
        mean:
          type: number
          title: Mean
        sd:
          type: number
          title: Sd
        q05:
          type: number
          title: Q05
          description: 5 % quantile
        q95:
          type: number
          title: Q95
          description: 95 % quantile
      type: object
      required:
      - mean
      - sd
      - q05
      - q95
      title: ParameterSummary
      description: A parameter of the student model in natural units (eps as is; lr and lapse as rates).
    PriorPublic:
      properties:
        cohort_id:
          type: string
          title: Cohort Id
        current:
          anyOf:
          - $ref: '#/components/schemas/PriorVersionPublic'
          - type: 'null'
          description: 'the version new students start from; null: never fit'
        prior:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Prior
          description: the current prior as its students' `teacher.params.prior` carries it (mixture in unconstrained coordinates)
        fit_on:
          items:
            $ref: '#/components/schemas/FitOnPublic'
          type: array
          title: Fit On
          description: the students the current version was fit on
        history:
          items:
            $ref: '#/components/schemas/PriorVersionPublic'
          type: array
          title: History
          description: every version, oldest first
      type: object
      required:
      - cohort_id
      - current
      - prior
      - fit_on
      - history
      title: PriorPublic
    PriorVersionPublic:
      properties:
        version:
          type: integer
          title: Version
        fitted_at:
          type: string
          format: date-time
          title: Fitted At
        trigger:
          type: string
          title: Trigger
          description: '`auto` (after `refit_every` finished students), `api:<key id>`, `cli`'
        students:
          type: integer
          title: Students
          description: the finished students it was fit on
        broad:
          type: number
          title: Broad
          description: share of a new student's belief drawn from the teacher's flat prior instead (robustness to a student
            unlike the cohort)
        summary:
          additionalProperties:
            $ref: '#/components/schemas/ParameterSummary'
          type: object
          title: Summary
          description: 'per parameter: the population the prior describes (its mixture, without the broad share)'
      type: object
      required:
      - version
      - fitted_at
      - trigger
      - students
      - broad
      - summary
      title: PriorVersionPublic
    Problem:
      additionalProperties: true
      description: An error, as RFC 9457 problem details (``application/problem+json``).
      properties:
        type:
          description: 'a URI reference naming the kind of problem: /problems/<code>'
          title: Type
          type: string
        title:
          description: the kind of problem in words
          title: Title
          type: string
        status:
          description: the HTTP status
          title: Status
          type: integer
        detail:
          description: what was wrong in this request and what to do
          title: Detail
          type: string
        code:
          description: stable slug of the problem, for programs
          title: Code
          type: string
        instance:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          description: the request path
          title: Instance
        errors:
          anyOf:
          - items:
              additionalProperties: true
              type: object
            type: array
          - type: 'null'
          default: null
          description: 'validation errors: loc, msg, type'
          title: Errors
      required:
      - type
      - title
      - status
      - detail
      - code
      title: Problem
      type: object
    RosterEntryPublic:
      properties:
        student_id:
          type: string
          title: Student Id
        cohort:
          anyOf:
          - type: string
          - type: 'null'
          title: Cohort
          description: the cohort it belongs to
        metadata:
          additionalProperties: true
          type: object
          title: Metadata
        teacher:
          type: string
          title: Teacher
        level:
          type: integer
          title: Level
        levels:
          anyOf:
          - type: integer
          - type: 'null'
          title: Levels
          description: N of a discrete curriculum
        difficulty:
          anyOf:
          - type: number
          - type: 'null'
          title: Difficulty
        high:
          anyOf:
          - type: number
          - type: 'null'
          title: High
          description: the top difficulty of a continuous curriculum
        graduated:
          type: boolean
          title: Graduated
        progress:
          type: number
          title: Progress
          description: progress to graduation, 0 to 1
        trials:
          type: integer
          title: Trials
        decisions:
          type: integer
          title: Decisions
        decision:
          type: string
          title: Decision
          description: the decision in force
        success:
          anyOf:
          - type: number
          - type: 'null'
          title: Success
          description: the teacher's success estimate in the decision in force
        last_trial_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Last Trial At
        flags:
          items:
            type: string
          type: array
          title: Flags
          description: stuck (no higher level than 10 decisions ago), idle (no trial for a day), off-level (a fifth or more
            of the last 50 trials at another level)
        cells:
          anyOf:
          - items:
              $ref: '#/components/schemas/CellPublic'
            type: array
          - type: 'null'
          title: Cells
          description: 'the progress grid''s cells (with `block`): one per session, in the order they began, or per `block`
            trials for a student whose trials carry no session'
      type: object
      required:
      - student_id
      - metadata
      - teacher
      - level
      - levels
      - difficulty
      - high
      - graduated
      - progress
      - trials
      - decisions
      - decision
      - success
      - last_trial_at
      - flags
      title: RosterEntryPublic
    RosterPublic:
      properties:
        items:
          items:
            $ref: '#/components/schemas/RosterEntryPublic'
          type: array
          title: Items
        count:
          type: integer
          title: Count
          description: students that match the filters
        students:
          type: integer
          title: Students
          description: students of the tenant (not archived)
        offset:
          type: integer
          title: Offset
      type: object
      required:
      - items
      - count
      - students
      - offset
      title: RosterPublic
    SessionList:
      properties:
        items:
          items:
            $ref: '#/components/schemas/SessionPublic'
          type: array
          title: Items
          description: one per session, in the order the sessions began
        count:
          type: integer
          title: Count
      type: object
      required:
      - items
      - count
      title: SessionList
    SessionPublic:
      properties:
        session_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Session Id
          description: 'the trials'' session_id; null: the trials sent without one'
        trials:
          type: integer
          title: Trials
        successes:
          type: integer
          title: Successes
        failures:
          type: integer
          title: Failures
        omissions:
          type: integer
          title: Omissions
        aborts:
          type: integer
          title: Aborts
        level_min:
          type: integer
          title: Level Min
          description: the lowest level a trial of the session ran at
        level_max:
          type: integer
          title: Level Max
        decisions:
          type: integer
          title: Decisions
          description: the teacher's decisions made after one of the session's trials (not the first assignment, not overrides)
        overrides:
          type: integer
          title: Overrides
          description: a trainer's overrides made after one of the session's trials
        first_seq:
          type: integer
          title: First Seq
          description: transcript position of the session's first trial
        last_seq:
          type: integer
          title: Last Seq
        first_trial_at:
          type: string
          format: date-time
          title: First Trial At
          description: the earliest started_at (received_at where a trial has none)
        last_trial_at:
          type: string
          format: date-time
          title: Last Trial At
          description: the latest ended_at (started_at, then received_at, where a trial has none)
        counted:
          type: integer
          title: Counted
          description: trials the teacher counted (verdict `counted`)
        success_rate:
          anyOf:
          - type: number
          - type: 'null'
          title: Success Rate
          description: 'successes among the counted trials; null: none counted'
        off_level:
          type: integer
          title: Off Level
          description: 'trials run at another level than assigned (verdict `off_level`): recorded, not counted'
        decrements:
          type: integer
          title: Decrements
          description: of `decisions`, those that lowered the level
        rigs:
          items:
            type: string
          type: array
          title: Rigs
          description: the rigs its trials ran on (`rig_id`), by name
      type: object
      required:
      - session_id
      - trials
      - successes
      - failures
      - omissions
      - aborts
      - level_min
      - level_max
      - decisions
      - overrides
      - first_seq
      - last_seq
      - first_trial_at
      - last_trial_at
      - counted
      - success_rate
      - off_level
      - decrements
      - rigs
      title: SessionPublic
    StudentCreate:
      properties:
        curriculum:
          anyOf:
          - oneOf:
            - $ref: '#/components/schemas/DiscreteCurriculum'
            - $ref: '#/components/schemas/ContinuousCurriculum'
            discriminator:
              propertyName: kind
              mapping:
                continuous: '#/components/schemas/ContinuousCurriculum'
                discrete: '#/components/schemas/DiscreteCurriculum'
          - type: 'null'
          title: Curriculum
          description: required unless the student is in a `cohort`
        teacher:
          anyOf:
          - $ref: '#/components/schemas/TeacherSpec'
          - type: 'null'
          description: required unless the student is in a `cohort`
        estimator:
          anyOf:
          - $ref: '#/components/schemas/EstimatorSpec'
          - type: 'null'
          description: 'for teachers that take one; null: its default'
        decide_every:
          type: integer
          maximum: 1000.0
          minimum: 1.0
          title: Decide Every
          description: counted trials per decision
          default: 3
        count_omission:
          type: boolean
          title: Count Omission
          description: count an omission as a failure (else record it only)
          default: false
        count_abort:
          type: boolean
          title: Count Abort
          description: count an abort as a failure (else record it only)
          default: false
        count_late:
          type: boolean
          title: Count Late
          description: 'keep the outcome of a trial run at the level assigned one decision earlier (an RL env or a rig that
            had not yet switched) as evidence about that level, verdict late, instead of off_level: at most decide_every per
            decision, taken in at the teacher''s next step. For vectorised RL and rigs that lag a trial behind; teachers with
            an estimator or a belief only (GET /v1/teachers: takes_late)'
          default: false
        applies:
          type: string
          enum:
          - now
          - next_trial
          - next_session
          title: Applies
          description: 'when a new assignment applies on the rig: `next_trial` (default): from the next trial the rig starts;
            `now`: at once, the trial under way included (a rig that can change its task mid-trial); `next_session`: at the
            start of the next session, the rest of this one stays at the level it started with (its trials are recorded off-level
            and not counted)'
          default: next_trial
        seed:
          anyOf:
          - type: integer
            maximum: 9007199254740991.0
            minimum: 0.0
          - type: 'null'
          title: Seed
          description: 'all teacher randomness derives from it; default: derived from the student id. At most 2^53 - 1: every
            JSON reader keeps it exact'
        metadata:
          additionalProperties: true
          type: object
          title: Metadata
          description: free JSON object, stored verbatim
        cohort:
          anyOf:
          - type: string
            pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          - type: 'null'
          title: Cohort
          description: 'the cohort it belongs to (PUT /v1/cohorts/{id} first): it takes the cohort''s shared config and starts
            from the cohort''s current learned prior (`prior_version`)'
      additionalProperties: false
      type: object
      title: StudentCreate
      description: 'PUT body. Repeating the same body is a no-op; another body for an existing id is 409. In a `cohort`, the

        cohort''s curriculum, teacher, estimator, block size and counting rules apply: leave them out (or send the

        same); the seed and metadata are the student''s own.'
      examples:
      - count_omission: false
        curriculum:
          kind: discrete
          levels: 5
        decide_every: 3
        metadata:
          line: c12
          species: mouse
        seed: 7
        teacher:
          name: adaptive
          params: {}
      - curriculum:
          high: 10
          increment: 1
          kind: continuous
          resolution: 0.01
        teacher:
          name: adaptive-cont
          params: {}
    StudentList:
      properties:
        items:
          items:
            $ref: '#/components/schemas/StudentPublic'
          type: array
          title: Items
        count:
          type: integer
          title: Count
          description: students matching, in all
        next_after:
          anyOf:
          - type: string
          - type: 'null'
          title: Next After
          description: pass as ?after= for the next page; null on the last page
      type: object
      required:
      - items
      - count
      title: StudentList
    StudentPublic:
      properties:
        student_id:
          type: string
          title: Student Id
        curriculum:
          oneOf:
          - $ref: '#/components/schemas/DiscreteCurriculum'
          - $ref: '#/components/schemas/ContinuousCurriculum'
          title: Curriculum
          discriminator:
            propertyName: kind
            mapping:
              continuous: '#/components/schemas/ContinuousCurriculum'
              discrete: '#/components/schemas/DiscreteCurriculum'
        teacher:
          $ref: '#/components/schemas/TeacherSpec'
          description: with every parameter explicit
        estimator:
          anyOf:
          - $ref: '#/components/schemas/EstimatorSpec'
          - type: 'null'
        decide_every:
          type: integer
          title: Decide Every
        count_omission:
          type: boolean
          title: Count Omission
        count_abort:
          type: boolean
          title: Count Abort
        count_late:
          type: boolean
          title: Count Late
          description: late outcomes kept as evidence about their level (verdict late)
          default: false
        seed:
          type: integer
          title: Seed
        applies:
          type: string
          enum:
          - now
          - next_trial
          - next_session
          title: Applies
          description: 'when a new assignment applies on the rig: `next_trial` (default): from the next trial the rig starts;
            `now`: at once, the trial under way included (a rig that can change its task mid-trial); `next_session`: at the
            start of the next session, the rest of this one stays at the level it started with (its trials are recorded off-level
            and not counted)'
        metadata:
          additionalProperties: true
          type: object
          title: Metadata
        config_sha256:
          type: string
          title: Config Sha256
          description: 'hash of the resolved config: check it on resume'
        created_at:
          type: string
          format: date-time
          title: Created At
        archived:
          type: boolean
          title: Archived
        archived_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Archived At
        last_archived_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Last Archived At
          description: when it was last archived (kept once unarchived)
        unarchived_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Unarchived At
          description: when it was last unarchived
        trial_count:
          type: integer
          title: Trial Count
        version:
          type: integer
          title: Version
          description: grows by one with every change to the student
        assignment:
          $ref: '#/components/schemas/AssignmentPublic'
        cohort:
          anyOf:
          - type: string
          - type: 'null'
          title: Cohort
          description: the cohort it belongs to
        prior_version:
          anyOf:
          - type: integer
          - type: 'null'
          title: Prior Version
          description: 'the version of its cohort''s prior it started from (its `teacher.params.prior`); null: the teacher''s
            flat prior'
      type: object
      required:
      - student_id
      - curriculum
      - teacher
      - estimator
      - decide_every
      - count_omission
      - count_abort
      - seed
      - applies
      - metadata
      - config_sha256
      - created_at
      - archived
      - archived_at
      - trial_count
      - version
      - assignment
      title: StudentPublic
    TeacherInfo:
      properties:
        name:
          type: string
          title: Name
        kind:
          type: string
          enum:
          - teacher
          - preset
          title: Kind
          description: 'preset: a teacher with a fixed estimator or params'
        curriculum:
          type: string
          title: Curriculum
          description: the curriculum kind it works on
        description:
          type: string
          title: Description
        estimator:
          anyOf:
          - type: string
          - type: 'null'
          title: Estimator
          description: 'the estimator used when none is given; null: takes none'
        params_schema:
          additionalProperties: true
          type: object
          title: Params Schema
          description: JSON Schema of the parameters
        defaults:
          additionalProperties: true
          type: object
          title: Defaults
        use_when:
          anyOf:
          - type: string
          - type: 'null'
          title: Use When
          description: when to choose this teacher, from the measured numbers
        takes_late:
          type: boolean
          title: Takes Late
          description: 'a student may set count_late with this teacher: it keeps an estimate or a belief that an outcome at
            the previous level can go into'
      type: object
      required:
      - name
      - kind
      - curriculum
      - description
      - estimator
      - params_schema
      - defaults
      - takes_late
      title: TeacherInfo
    TeacherSpec:
      properties:
        name:
          type: string
          maxLength: 64
          minLength: 1
          title: Name
          description: teacher name as `teachd bench` uses it (see GET /v1/teachers)
        params:
          additionalProperties: true
          type: object
          title: Params
          description: teacher parameters; omitted ones take defaults
      additionalProperties: false
      type: object
      required:
      - name
      title: TeacherSpec
    TrialList:
      properties:
        items:
          items:
            $ref: '#/components/schemas/TrialPublic'
          type: array
          title: Items
        count:
          type: integer
          title: Count
          description: trials the student has in all
        next_after:
          anyOf:
          - type: integer
          - type: 'null'
          title: Next After
          description: pass as ?after= for the next page; null on the last page
      type: object
      required:
      - items
      - count
      title: TrialList
    TrialPublic:
      properties:
        seq:
          type: integer
          title: Seq
          description: position in the transcript, from 1
        trial_id:
          type: string
          title: Trial Id
        session_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Session Id
          description: the session the client said the trial belongs to
        level:
          type: integer
          title: Level
          description: the grid level the trial ran at (from difficulty when only that was sent)
        difficulty:
          anyOf:
          - type: number
          - type: 'null'
          title: Difficulty
          description: 'continuous curricula: the difficulty as reported'
        outcome:
          type: string
          enum:
          - success
          - failure
          - omission
          - abort
          title: Outcome
        verdict:
          anyOf:
          - type: string
            enum:
            - counted
            - off_level
            - not_counted
            - late
            - voided
          - type: 'null'
          title: Verdict
          description: 'counted; off_level (run at a level other than its assignment); not_counted (an omission or abort the
            config does not count); late (run under an earlier assignment, by its assignment_seq or count_late: kept as evidence
            about the level it ran at); voided (a correction took it out of the count); null while the trial awaits the teacher'
        assigned_level:
          anyOf:
          - type: integer
          - type: 'null'
          title: Assigned Level
          description: 'the assignment''s level the trial was judged against: the one in force when it was applied, or, for
            a trial that gave its assignment_seq, that assignment''s (null while it awaits the teacher)'
        reason:
          anyOf:
          - type: string
          - type: 'null'
          title: Reason
          description: why it did not count, in words (null when it counted)
        started_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Started At
        ended_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Ended At
        response_time_s:
          anyOf:
          - type: number
          - type: 'null'
          title: Response Time S
        rig_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Rig Id
        params:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Params
        received_at:
          type: string
          format: date-time
          title: Received At
        voided_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Voided At
          description: 'when it was voided (POST .../trials/{trial_id}/void); null: it stands'
        void_reason:
          anyOf:
          - type: string
          - type: 'null'
          title: Void Reason
        voided_by:
          anyOf:
          - type: string
          - type: 'null'
          title: Voided By
        assignment_seq:
          anyOf:
          - type: integer
          - type: 'null'
          title: Assignment Seq
          description: 'the seq of the assignment the client said it ran the trial under (null: it did not say)'
        assignment_local:
          type: boolean
          title: Assignment Local
          description: that assignment was decided by the client's own engine
          default: false
      type: object
      required:
      - seq
      - trial_id
      - level
      - outcome
      - verdict
      - assigned_level
      - started_at
      - ended_at
      - response_time_s
      - rig_id
      - params
      - received_at
      title: TrialPublic
    VoidCreate:
      properties:
        reason:
          type: string
          maxLength: 2000
          minLength: 1
          pattern: ^[^\x00-\x08\x0b\x0c\x0e-\x1f\x7f\ud800-\udfff]*$
          title: Reason
          description: why, for the record; a retry with the same reason answers the same void
        by:
          anyOf:
          - type: string
            maxLength: 128
            minLength: 1
            pattern: ^[^\x00-\x08\x0b\x0c\x0e-\x1f\x7f\ud800-\udfff]*$
          - type: 'null'
          title: By
          description: 'who voids it; default: the calling key''s id'
      additionalProperties: false
      type: object
      required:
      - reason
      title: VoidCreate
      description: Take a wrongly entered trial out of the count. It stays in the transcript, marked.
    VoidPublic:
      properties:
        trial_id:
          type: string
          title: Trial Id
        seq:
          type: integer
          title: Seq
          description: the trial's position in the transcript (it keeps it)
        voided_at:
          type: string
          format: date-time
          title: Voided At
        reason:
          type: string
          title: Reason
        by:
          anyOf:
          - type: string
          - type: 'null'
          title: By
      type: object
      required:
      - trial_id
      - seq
      - voided_at
      - reason
      - by
      title: VoidPublic
    VoidedPublic:
      properties:
        void:
          $ref: '#/components/schemas/VoidPublic'
        superseded:
          items:
            $ref: '#/components/schemas/DecisionPublic'
          type: array
          title: Superseded
          description: the decisions it superseded (kept, marked)
        decisions:
          items:
            $ref: '#/components/schemas/DecisionPublic'
          type: array
          title: Decisions
          description: the decisions the replay stored in their place
        assignment:
          $ref: '#/components/schemas/AssignmentPublic'
      type: object
      required:
      - void
      - superseded
      - decisions
      - assignment
      title: VoidedPublic
      description: 'A void and what it did: the decisions after the trial, recomputed by replaying the corrected transcript.'
    LocalDecision:
      additionalProperties: false
      description: A decision the client's own engine made (``teachd rig --local-engine``).
      properties:
        seq:
          maximum: 2147483647
          minimum: 1
          title: Seq
          type: integer
        level:
          maximum: 100000
          minimum: 1
          title: Level
          type: integer
      required:
      - seq
      - level
      title: LocalDecision
      type: object
    TrialCreate:
      additionalProperties: false
      anyOf:
      - properties:
          level:
            maximum: 100000
            minimum: 1
            type: integer
        required:
        - level
      - properties:
          difficulty:
            type: number
        required:
        - difficulty
      description: 'One trial as the rig ran it. Put any other field the rig records under ``params``.


        Strict types: a number is not taken from a string or a boolean, nor a time from a number (ISO 8601 text).'
      properties:
        trial_id:
          description: 'the client''s id: a repeat is acknowledged, never applied twice'
          pattern: ^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$
          title: Trial Id
          type: string
        session_id:
          anyOf:
          - maxLength: 128
            minLength: 1
            pattern: ^[^\x00-\x08\x0b\x0c\x0e-\x1f\x7f\ud800-\udfff]*$
            type: string
          - type: 'null'
          default: null
          description: 'the session (a lab''s run of trials, an RL rollout) the trial belongs to: exports and GET .../sessions
            group by it'
          title: Session Id
        level:
          anyOf:
          - maximum: 100000
            minimum: 1
            type: integer
          - type: 'null'
          default: null
          description: 'the level actually delivered (continuous curricula: the grid index); give level, difficulty or both'
          title: Level
        difficulty:
          anyOf:
          - type: number
          - type: 'null'
          default: null
          description: 'continuous curricula: the difficulty actually delivered; it counts at the nearest grid level round((difficulty
            - low) / resolution), which must lie within the curriculum''s (low, high]; with level, both must name the same
            grid level. Discrete curricula: send level instead'
          title: Difficulty
        outcome:
          anyOf:
          - pattern: ^(?:[sS][uU][cC][cC][eE][sS][sS]|[fF][aA][iI][lL][uU][rR][eE]|[oO][mM][iI][sS][sS][iI][oO][nN]|[aA][bB][oO][rR][tT]|[cC][oO][rR][rR][eE][cC][tT]|[hH][iI][tT]|[rR][eE][wW][aA][rR][dD][eE][dD]|[rR][eE][wW][aA][rR][dD]|[pP][aA][sS][sS]|[tT][rR][uU][eE]|1|[iI][nN][cC][oO][rR][rR][eE][cC][tT]|[eE][rR][rR][oO][rR]|[wW][rR][oO][nN][gG]|[fF][aA][iI][lL]|[pP][uU][nN][iI][sS][hH][eE][dD]|[fF][aA][lL][sS][eE][
              _-]+[aA][lL][aA][rR][mM]|[fF][aA][lL][sS][eE]|0|[oO][mM][iI][tT]|[oO][mM][iI][tT][tT][eE][dD]|[nN][oO][ _-]+[rR][eE][sS][pP][oO][nN][sS][eE]|[nN][oO][rR][eE][sS][pP][oO][nN][sS][eE]|[tT][iI][mM][eE][oO][uU][tT]|[aA][bB][oO][rR][tT][eE][dD]|[bB][aA][iI][lL][eE][dD]|[pP][rR][eE][mM][aA][tT][uU][rR][eE]|[eE][aA][rR][lL][yY])$
            type: string
          - type: boolean
          - enum:
            - 0
            - 1
          description: 'stored as one of success, failure, omission, abort. Accepted: success, failure, omission, abort; or
            (any case) correct, hit, rewarded, reward, pass, incorrect, error, wrong, fail, punished, false_alarm, omit, omitted,
            no_response, noresponse, timeout, aborted, bailed, premature, early; or true / false, 1 / 0 (correct or not).
            The student''s config says whether omission and abort count as failures'
          title: Outcome
        started_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          default: null
          description: ISO 8601 with a zone (2026-12-16T14:03:12Z, ...+01:00); a time without one is refused
          title: Started At
        ended_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          default: null
          description: as started_at; not before it
          title: Ended At
        response_time_s:
          anyOf:
          - maximum: 10000000.0
            minimum: 0.0
            type: number
          - type: 'null'
          default: null
          title: Response Time S
        rig_id:
          anyOf:
          - maxLength: 128
            minLength: 1
            pattern: ^[^\x00-\x08\x0b\x0c\x0e-\x1f\x7f\ud800-\udfff]*$
            type: string
          - type: 'null'
          default: null
          title: Rig Id
        params:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          default: null
          description: free JSON object (stimulus, reward, ...), stored verbatim
          title: Params
        assignment_seq:
          anyOf:
          - maximum: 2147483647
            minimum: 0
            type: integer
          - type: 'null'
          default: null
          description: 'the seq of the assignment the trial ran under (every answer that carries an assignment has it): the
            trial is judged against that assignment, not the one in force when it arrives, and a trial run under an earlier
            one is evidence about the level it ran at (verdict late). Omitted: judged against the assignment in force on arrival.
            Not part of the trial''s identity: a repeat of the trial_id with another assignment_seq is a duplicate, and the
            stored one stands'
          title: Assignment Seq
        assignment_local:
          default: false
          description: 'assignment_seq names a decision the client''s own engine made (a rig that kept teaching while the
            daemon was unreachable): where the daemon''s decision of that seq names another level, the trial is evidence about
            the level it ran at (late), never off_level'
          title: Assignment Local
          type: boolean
        local_decision:
          anyOf:
          - $ref: '#/components/schemas/LocalDecision'
          - type: 'null'
          default: null
          description: 'the client''s own engine decided after this trial: the daemon''s decision here, when it is the same,
            is recorded as made at the rig (reason "decided at the rig")'
      required:
      - trial_id
      - outcome
      title: TrialCreate
      type: object
    TrialBatch:
      additionalProperties: false
      examples:
      - block_end: false
        trials:
        - ended_at: '2026-01-05T09:00:02.5Z'
          level: 1
          outcome: success
          params:
            stimulus:
              contrast: 0.25
          response_time_s: 0.41
          rig_id: rig-3
          session_id: '2026-01-05'
          started_at: '2026-01-05T09:00:00Z'
          trial_id: 2026-01-05:0
        - ended_at: '2026-01-05T09:00:06Z'
          level: 1
          outcome: failure
          params:
            stimulus:
              contrast: 0.25
          response_time_s: 0.41
          rig_id: rig-3
          session_id: '2026-01-05'
          started_at: '2026-01-05T09:00:04Z'
          trial_id: 2026-01-05:1
      properties:
        trials:
          description: applied in order; 1 to 1000
          items:
            $ref: '#/components/schemas/TrialCreate'
          maxItems: 1000
          minItems: 1
          title: Trials
          type: array
        block_end:
          default: false
          description: 'these trials end a block (an RL rollout, a session): after them the teacher decides at once on the
            counted outcomes pending, even fewer than decide_every (none: no decision). The decision''s reason is "block end".
            A batch of repeats only decides nothing'
          title: Block End
          type: boolean
      required:
      - trials
      title: TrialBatch
      type: object
    TrialAnswer:
      description: What became of one trial of the batch, in the batch's order.
      properties:
        trial_id:
          title: Trial Id
          type: string
        seq:
          anyOf:
          - type: integer
          - type: 'null'
          description: its position in the transcript (null for a duplicate)
          title: Seq
        verdict:
          anyOf:
          - enum:
            - counted
            - off_level
            - not_counted
            - late
            - voided
            - duplicate
            type: string
          - type: 'null'
          description: 'counted; off_level (run at a level other than its assignment: recorded, not counted); not_counted
            (an omission or abort the config does not count); late (run under an earlier assignment, by its assignment_seq
            or count_late: kept as evidence about the level it ran at); duplicate (the id was stored already: acknowledged,
            not applied); null while the trial awaits the teacher (decision_pending)'
          title: Verdict
        level:
          description: the grid level it ran at
          title: Level
          type: integer
        assigned_level:
          anyOf:
          - type: integer
          - type: 'null'
          description: 'the assignment it met (null: a duplicate, or pending)'
          title: Assigned Level
        reason:
          anyOf:
          - type: string
          - type: 'null'
          description: why it did not count, in words (null when it counted)
          title: Reason
      required:
      - trial_id
      - seq
      - verdict
      - level
      - assigned_level
      - reason
      title: TrialAnswer
      type: object
    TrialsPostedPublic:
      properties:
        accepted:
          description: trials new to the transcript
          title: Accepted
          type: integer
        duplicates:
          description: trials whose id was already stored (acknowledged, not applied)
          title: Duplicates
          type: integer
        counted:
          description: accepted trials that counted toward a block
          title: Counted
          type: integer
        decisions:
          description: decisions these trials led to, in order
          items:
            $ref: '#/components/schemas/DecisionPublic'
          title: Decisions
          type: array
        trials:
          description: each trial's verdict, in the batch's order
          items:
            $ref: '#/components/schemas/TrialAnswer'
          title: Trials
          type: array
        assignment:
          $ref: '#/components/schemas/AssignmentPublic'
        decision_pending:
          default: false
          description: 'the trials are stored, but the teacher had not judged them within the server''s wait budget: counted,
            decisions and the trials'' verdicts say nothing yet and assignment is the one that stood; GET .../assignment?wait=S
            picks up the new one'
          title: Decision Pending
          type: boolean
      required:
      - accepted
      - duplicates
      - counted
      - decisions
      - trials
      - assignment
      title: TrialsPostedPublic
      type: object
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: 'an API key: `teachd keys create --tenant NAME`'
