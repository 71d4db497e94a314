"""Whether the service's model is ready: a warm-up inference at start-up, then a count of failures.

``ModelHealth.ready`` is what ``GET /readyz`` reports. It turns true when the model, loaded at
start-up, has run one inference on a synthetic panorama (``warm_up``): a model that loads but
fails at run time (an output of the wrong shape, say) is never ready. It turns false again after
``ready_after_failures`` model failures in a row, and true with the next success.

**Readiness recovers.** While not ready for failures, ``POST /layout`` is refused (503
``model_not_ready``), so no request could bring the success that resets the count. Instead the
app runs ``recover`` in the background: every ``SEG2REG_READY_PROBE_S`` seconds (2 by default) it
sends the warm-up panorama through the same path a request takes (an inference thread, a worker
process), and one success makes the model ready again, without a restart: once the cause is gone
(a worker replaced after a crash, a file system back), ready again within about one probe
interval plus one inference. ``/readyz`` says why it is not ready and that probes retry.

**What a liveness probe should watch.** ``GET /healthz``, which answers 200 for as long as the
process serves HTTP, whatever the model: restarting does not mend a bad model file, and a model
that fails for a while recovers by itself. ``GET /readyz`` (readiness) is for taking the instance
out of a load balancer while it is not ready.

``problem`` is what a client may read: never a path or a library's message, which only the
server log gets.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Awaitable, Callable

import anyio
import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.errors import NoValidLayoutError, Seg2RegError
from seg2reg.service.runtime.predictor import LayoutPredictor

logger = logging.getLogger(__name__)

NOT_LOADED = "the model could not be loaded (the server log says why)"
WARM_UP_FAILED = "the model failed its warm-up inference (the server log says why)"
FAILING = (
    "the model failed on the last {count} requests (the server log says why); a probe inference "
    "retries every {interval:g} s and the first success makes it ready again"
)


class ModelHealth:
    """Readiness of one app's model; thread-safe.

    Args:
        ready_after_failures: consecutive failures that make the model not ready.
    """

    def __init__(self, ready_after_failures: int, probe_interval_s: float = 2.0) -> None:
        self.ready_after_failures = ready_after_failures
        self.probe_interval_s = probe_interval_s
        self.ready = False
        self.problem = NOT_LOADED
        self.consecutive_failures = 0
        self._failing = False
        self._lock = threading.Lock()

    def warmed_up(self) -> None:
        with self._lock:
            self.ready, self.problem, self.consecutive_failures, self._failing = True, "", 0, False

    def not_ready(self, problem: str) -> None:
        with self._lock:
            self.ready, self.problem, self._failing = False, problem, False

    def failed(self) -> None:
        """One more model failure; the model stops being ready at ``ready_after_failures`` in a row."""
        with self._lock:
            self.consecutive_failures += 1
            if self.consecutive_failures >= self.ready_after_failures:
                self.ready = False
                self.problem = FAILING.format(count=self.consecutive_failures, interval=self.probe_interval_s)
                self._failing = True

    def succeeded(self) -> None:
        with self._lock:
            self.consecutive_failures = 0
            if self._failing:
                self.ready, self.problem, self._failing = True, "", False

    def failing(self) -> bool:
        """Whether the model is not ready for failures at run time (what ``recover`` probes)."""
        return self._failing


def probe_panorama(height: int, width: int) -> NDArray[np.uint8]:
    """The smooth random (height, width, 3) panorama of the warm-up and the recovery probes."""
    rng = np.random.default_rng(0)
    coarse = rng.integers(0, 256, (8, 16, 3), dtype=np.uint8)
    return np.ascontiguousarray(np.kron(coarse, np.ones((height // 8, width // 16, 1), dtype=np.uint8)))


async def recover(health: ModelHealth, probe: Callable[[], Awaitable[object]]) -> None:
    """For ever: every ``health.probe_interval_s`` while ``health.failing()``, await ``probe()``
    (one inference of ``probe_panorama`` by the path requests take); its success, or a density that
    describes no room, makes ``health`` ready. A failure is logged and retried at the next interval."""
    while True:
        await anyio.sleep(health.probe_interval_s)
        if not health.failing():
            continue
        try:
            await probe()
        except NoValidLayoutError:
            pass
        except Exception as exc:  # noqa: BLE001 — the probe's failure is what keeps the model not ready
            logger.warning("readiness probe failed: %s", getattr(exc, "message", repr(exc)))
            continue
        logger.info("readiness probe passed: the model is ready again")
        health.succeeded()


def warm_up(predictor: LayoutPredictor, health: ModelHealth) -> None:
    """Run the model once on a smooth random panorama of its input size; update ``health``.

    A density that describes no room is a pass (the network ran and the engine read its output);
    any other error, or an unexpected exception, is a failure logged here.
    """
    panorama = probe_panorama(*predictor.input_size)
    try:
        predictor.predict(panorama)
    except NoValidLayoutError:
        pass
    except Seg2RegError as exc:
        logger.error("warm-up inference failed: %s: %s", exc.code, exc.message)
        health.not_ready(WARM_UP_FAILED)
        return
    except Exception:
        logger.exception("warm-up inference failed")
        health.not_ready(WARM_UP_FAILED)
        return
    health.warmed_up()
