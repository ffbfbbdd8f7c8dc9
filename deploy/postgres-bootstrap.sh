#!/usr/bin/env bash
# Create the PostgreSQL role and database for teachd, migrate the schema, and make the first API key.
#
#   PGHOST=db.internal PGUSER=postgres ./postgres-bootstrap.sh [ROLE] [DATABASE] [TENANT]
#
# Runs psql as a superuser (PG* environment variables pick the server and the admin login), then
# `teachd migrate` and `teachd keys create` as the new role. The role's password is TEACHD_DB_PASSWORD,
# or a random one for a new role. Safe to run again: an existing role keeps its password (give it as
# TEACHD_DB_PASSWORD), the database is kept, the migration is a no-op at head, and each run prints a key.
set -euo pipefail

ROLE="${1:-teachd}"
DATABASE="${2:-teachd}"
TENANT="${3:-default}"
TEACHD="${TEACHD:-teachd}"
HOST="${PGHOST:-127.0.0.1}"
PORT="${PGPORT:-5432}"

EXISTS=$(psql -tA -d postgres -c "SELECT 1 FROM pg_roles WHERE rolname = '${ROLE//\'/}'")
if [[ -n "$EXISTS" && -z "${TEACHD_DB_PASSWORD:-}" ]]; then
    echo "role ${ROLE} exists: set TEACHD_DB_PASSWORD to its password (it is not changed)" >&2
    exit 2
fi
PASSWORD="${TEACHD_DB_PASSWORD:-$(head -c 24 /dev/urandom | base64 | tr -d '/+=')}"

psql -v ON_ERROR_STOP=1 -d postgres --set=role="$ROLE" --set=db="$DATABASE" --set=pw="$PASSWORD" <<'SQL'
SELECT format('CREATE ROLE %I LOGIN PASSWORD %L', :'role', :'pw')
 WHERE NOT EXISTS (SELECT 1 FROM pg_roles WHERE rolname = :'role') \gexec
SELECT format('CREATE DATABASE %I OWNER %I', :'db', :'role')
 WHERE NOT EXISTS (SELECT 1 FROM pg_database WHERE datname = :'db') \gexec
SELECT format('REVOKE ALL ON DATABASE %I FROM PUBLIC', :'db') \gexec
SELECT format('GRANT CONNECT, TEMPORARY ON DATABASE %I TO %I', :'db', :'role') \gexec
SQL
# The role owns its database, so its tables live in a schema it owns (not public, which PG 15 locks down).
psql -v ON_ERROR_STOP=1 -d "$DATABASE" --set=role="$ROLE" <<'SQL'
SELECT format('CREATE SCHEMA IF NOT EXISTS %I AUTHORIZATION %I', :'role', :'role') \gexec
SQL

URL="postgresql://${ROLE}:${PASSWORD}@${HOST}:${PORT}/${DATABASE}"
"$TEACHD" migrate --db "$URL"
echo "first key for tenant '${TENANT}' (store it; it is not shown again):" >&2
"$TEACHD" keys create --tenant "$TENANT" --label bootstrap --db "$URL"
echo "put this in /etc/teachd/teachd.env:  TEACHD_DB_URL=${URL}" >&2
