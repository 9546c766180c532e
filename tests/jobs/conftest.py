from tests.db import fixtures

# Shared fixtures of the service tests.
db = fixtures.db
db_url = fixtures.db_url
