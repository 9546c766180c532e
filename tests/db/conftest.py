from tests.db import fixtures

# Shared fixtures of the service tests; the store tests run on SQLite and on PostgreSQL.
db = fixtures.db
db_url = fixtures.any_db_url
blank_db_url = fixtures.blank_db_url
