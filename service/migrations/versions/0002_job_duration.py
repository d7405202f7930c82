"""jobs.duration_seconds: start to success, stored once, so /metrics aggregates in SQL.

Revision ID: 0002
Revises: 0001
"""

import datetime as dt

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def _utc(t: dt.datetime) -> dt.datetime:
    return t if t.tzinfo else t.replace(tzinfo=dt.UTC)


def upgrade() -> None:
    op.add_column("jobs", sa.Column("duration_seconds", sa.Float, nullable=True))
    ts = sa.DateTime(timezone=True)
    jobs = sa.table(
        "jobs",
        sa.column("id", sa.String),
        sa.column("status", sa.String),
        sa.column("started_at", ts),
        sa.column("finished_at", ts),
        sa.column("duration_seconds", sa.Float),
    )
    bind = op.get_bind()
    done = bind.execute(
        sa.select(jobs.c.id, jobs.c.started_at, jobs.c.finished_at).where(
            jobs.c.status == "succeeded", jobs.c.started_at.is_not(None), jobs.c.finished_at.is_not(None)
        )
    ).all()
    rows = [{"jid": i, "d": max(0.0, (_utc(f) - _utc(s)).total_seconds())} for i, s, f in done]
    if rows:
        bind.execute(
            jobs.update().where(jobs.c.id == sa.bindparam("jid")).values(duration_seconds=sa.bindparam("d")), rows
        )


def downgrade() -> None:
    op.drop_column("jobs", "duration_seconds")
