"""Whether the service's model is ready: a warm-up inference at start-up, then a count of failures.

``ModelHealth.ready`` is what ``GET /readyz`` reports. It turns true when the model, loaded at
start-up, has run one inference on a synthetic panorama (``warm_up``): a model that loads but
fails at run time (an output of the wrong shape, say) is never ready. It turns false again after
``ready_after_failures`` model failures in a row, and true with the next success.

``problem`` is what a client may read: never a path or a library's message, which only the
server log gets.
"""

from __future__ import annotations

import logging
import threading

import numpy as np

from seg2reg.service.errors import NoValidLayoutError, Seg2RegError
from seg2reg.service.predictor import LayoutPredictor

logger = logging.getLogger(__name__)

NOT_LOADED = "the model could not be loaded (the server log says why)"
WARM_UP_FAILED = "the model failed its warm-up inference (the server log says why)"
FAILING = "the model failed on the last {count} requests (the server log says why)"


class ModelHealth:
    """Readiness of one app's model; thread-safe.

    Args:
        ready_after_failures: consecutive failures that make the model not ready.
    """

    def __init__(self, ready_after_failures: int) -> None:
        self.ready_after_failures = ready_after_failures
        self.ready = False
        self.problem = NOT_LOADED
        self.consecutive_failures = 0
        self._lock = threading.Lock()

    def warmed_up(self) -> None:
        with self._lock:
            self.ready, self.problem, self.consecutive_failures = True, "", 0

    def not_ready(self, problem: str) -> None:
        with self._lock:
            self.ready, self.problem = False, problem

    def failed(self) -> None:
        """One more model failure; the model stops being ready at ``ready_after_failures`` in a row."""
        with self._lock:
            self.consecutive_failures += 1
            if self.consecutive_failures >= self.ready_after_failures:
                self.ready = False
                self.problem = FAILING.format(count=self.consecutive_failures)

    def succeeded(self) -> None:
        with self._lock:
            self.consecutive_failures = 0
            if self.problem.startswith("the model failed on the last"):
                self.ready, self.problem = True, ""


def warm_up(predictor: LayoutPredictor, health: ModelHealth) -> None:
    """Run the model once on a smooth random panorama of its input size; update ``health``.

    A density that describes no room is a pass (the network ran and the engine read its output);
    any other error, or an unexpected exception, is a failure logged here.
    """
    height, width = predictor.input_size
    rng = np.random.default_rng(0)
    coarse = rng.integers(0, 256, (8, 16, 3), dtype=np.uint8)
    panorama = np.ascontiguousarray(np.kron(coarse, np.ones((height // 8, width // 16, 1), dtype=np.uint8)))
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
