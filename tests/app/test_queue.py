"""The review queue: least certain first over every wall, filtered by status, type and score; progress."""

from __future__ import annotations

from app.queue import QueueFilter, margin, progress, queue
from pipeline.models import UNKNOWN
from tests.app.conftest import detection


def test_the_queue_puts_the_least_certain_first_and_filters() -> None:
    sure = detection("sure", "E", score=0.97)
    torn = detection("torn", "E", score=0.5, alternatives=(("switch", 0.45),))
    doubtful = detection("doubtful", "P-south", score=0.6)
    done = detection("done", "E", "confirmed", score=0.4)
    assert margin(torn) < margin(doubtful) < margin(sure)
    assert [d.id for d in queue([sure, torn, doubtful, done], QueueFilter())] == ["torn", "doubtful", "sure"]
    assert [d.id for d in queue([sure, torn, doubtful, done], QueueFilter(), wall="E")] == ["torn", "sure"]
    assert [d.id for d in queue([sure, done], QueueFilter(status="all"))] == ["done", "sure"]
    assert [d.id for d in queue([sure, torn], QueueFilter(score_range=(0.9, 1.0)))] == ["sure"]
    assert [d.id for d in queue([sure], QueueFilter(type="switch"))] == []
    assert queue([sure], QueueFilter(status="<script>")) == [sure], "an unknown status is the open queue"
    assert str(progress([sure, done])) == "1 of 2 reviewed"
    assert str(progress([sure, done], "P-south")) == "0 of 0 reviewed"


def test_unknown_objects_come_before_confident_proposals_and_can_be_listed_alone() -> None:
    sure = detection("sure", "E", score=0.97)
    box = detection("box", "E", score=0.99).model_copy(update={"type": UNKNOWN})
    assert [d.id for d in queue([sure, box], QueueFilter())] == ["box", "sure"]
    assert [d.id for d in queue([sure, box], QueueFilter(type=UNKNOWN))] == ["box"]
