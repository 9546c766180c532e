from tests.db.fixtures import db, db_url  # noqa: F401
