"""A request holds its admission place from its headers (``LoadShedding``, ``Admission.arriving``),
and only a refusal the full queue had no place for shortens the queue: driven through the ASGI
middleware and ``Admission`` directly."""

from __future__ import annotations

import anyio

from seg2reg.service.rest.admission import Admission
from seg2reg.service.rest.middleware import LoadShedding

Message = dict


def _scope() -> dict:
    return {"type": "http", "method": "POST", "path": "/layout", "headers": []}


class _Sent(list):
    """An ASGI ``send`` that keeps what it is sent."""

    async def __call__(self, message: Message) -> None:
        self.append(message)


def _response_start(sent: list[Message]) -> Message:
    return next(m for m in sent if m["type"] == "http.response.start")


def test_uploads_still_arriving_hold_their_places_so_no_more_bodies_are_read() -> None:
    """1 running + 1 queued place: two uploads whose bodies are still arriving take both, so a third
    is refused before a byte of its body is read (it was let in, and every upload was read into
    memory before admission: 48 uploads of 60 MB held 3 GB). Their places free when they finish."""
    admission = Admission(max_concurrent=1, max_queue=1, memory_budget_bytes=1000, queue_timeout_s=1)
    release = anyio.Event()
    entered: list[int] = []

    async def uploading(scope, receive, send) -> None:  # type: ignore[no-untyped-def]
        entered.append(admission.arriving)
        await release.wait()

    async def never_read() -> Message:
        raise AssertionError("a refused request's body was read")

    shedding = LoadShedding(uploading, admission=admission, path="/layout")
    refused, ignored = _Sent(), _Sent()

    async def scenario() -> None:
        async with anyio.create_task_group() as tasks:
            for _ in range(2):
                tasks.start_soon(shedding, _scope(), never_read, ignored)
            await anyio.sleep(0.05)
            assert admission.arriving == 2 and admission.admitted == 0 and admission.crowded()
            await shedding(_scope(), never_read, refused)
            release.set()
        assert admission.arriving == 0 and not admission.crowded()

    anyio.run(scenario)
    assert entered == [1, 2]
    start = _response_start(refused)
    assert start["status"] == 503 and (b"retry-after", b"1") in start["headers"]
    assert b'"overloaded"' in b"".join(m.get("body", b"") for m in refused)


def test_refusals_while_the_queue_is_short_do_not_keep_it_short() -> None:
    """Only a request that not even the full queue had a place for shortens the queue: the refusals
    the short queue causes leave it to end on time (8 closed-loop clients after a burst were
    refused every second for 20 s, load they were never refused for from an idle service)."""
    now = [0.0]
    admission = Admission(2, 6, 1000, 1.0, overload_queue=2, overload_window_s=2.0, clock=lambda: now[0])
    admission.arriving = 8
    admission.refusal()  # the burst: 8 places held, one more refused
    assert admission.queue_limit() == 2
    admission.arriving = 4
    for _ in range(3):  # the short queue's own refusals, 0.6 s apart
        now[0] += 0.6
        assert admission.crowded()
        admission.refusal()
    now[0] = 2.1
    assert admission.queue_limit() == 6 and not admission.crowded()
