"""The head camera's frames rendered off the tick's critical path (docs/design.md#simulation).

At a tick whose image (or depth) is due, the sim copies the state (``mj_copyData`` into one of a
few preallocated ``MjData``: ~15 µs, where rendering takes milliseconds) and steps on; a worker
thread renders the copy with its own renderers (an EGL context belongs to the thread that made
it) and publishes the frame, stamped with the capture tick. MuJoCo renders with the GIL
released, so the render and the sim's physics run on two cores. The frame is the one an in-line
render of that state gives, pixel for pixel: what changes is only when it is published.

A frame waits for a free copy when every one is in use (lockstep: nothing is lost); with
``drop_when_busy`` (realtime) it is dropped instead, as a camera drops frames the host does not
take in time, and counted.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass

import mujoco

from common.messages import Image
from common.robot import Robot
from sim_bridge.params import SimParams
from sim_bridge.sensors import Camera, DepthCamera

log = logging.getLogger(__name__)

FREE_WAIT_S = 0.5  # lockstep: how often a capture waiting for a free copy checks the worker

Publish = Callable[[str, Image], None]
"""Publish a rendered frame: ``("image" | "depth", message)``."""


@dataclass(frozen=True)
class Frame:
    """What a tick captured for rendering: its stamp, and which of the two images are due."""

    stamp_ns: int
    image: bool
    depth: bool


@dataclass
class _Job:
    frame: Frame
    data: mujoco.MjData


class RenderWorker:
    """Renders captured states on its own thread, from the camera of the robot whose names
    start with ``prefix``, and hands each frame to ``deliver`` in capture order. Call
    :meth:`close`; :attr:`error` holds what stopped the worker, if anything (the sim checks it
    at each capture)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        robot: Robot,
        deliver: Publish,
        *,
        depth: bool,
        slots: int,
        drop_when_busy: bool,
        params: SimParams | None = None,
        prefix: str = "",
    ) -> None:
        self._model = model
        self._prefix = prefix
        self._robot = robot
        self._deliver = deliver
        self._depth = depth
        self._params = params
        self._drop_when_busy = drop_when_busy
        self._free: queue.SimpleQueue[mujoco.MjData] = queue.SimpleQueue()
        for _ in range(slots):
            self._free.put(mujoco.MjData(model))
        self._jobs: queue.SimpleQueue[_Job | None] = queue.SimpleQueue()
        self._ready = threading.Event()
        self.dropped = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="render", daemon=True)
        self._thread.start()
        self._ready.wait()
        self._raise_if_failed()

    def capture(self, data: mujoco.MjData, frame: Frame) -> bool:
        """Copy ``data`` for ``frame``'s render; False when it was dropped (every copy busy,
        ``drop_when_busy``)."""
        while True:
            self._raise_if_failed()
            try:
                copy = self._free.get(block=not self._drop_when_busy, timeout=FREE_WAIT_S)
                break
            except queue.Empty:
                if self._drop_when_busy:
                    self.dropped += 1
                    if self.dropped == 1:
                        log.warning("render: the worker is behind; dropping frames (counted)")
                    return False
        mujoco.mj_copyData(copy, self._model, data)
        self._jobs.put(_Job(frame, copy))
        return True

    def close(self) -> None:
        """Render what was captured, then stop the thread and free its renderers."""
        self._jobs.put(None)
        self._thread.join()

    def _raise_if_failed(self) -> None:
        if self.error is not None:
            raise RuntimeError(f"the render worker stopped: {self.error!r}") from self.error

    def _run(self) -> None:
        camera = depth_camera = None
        try:
            camera = Camera(self._model, self._robot, self._params, self._prefix)
            depth_camera = (
                DepthCamera(self._model, self._robot, self._prefix) if self._depth else None
            )
        except BaseException as exc:  # no EGL, say: said at the next capture
            self.error = exc
        finally:
            self._ready.set()
        try:
            while self.error is None and (job := self._jobs.get()) is not None:
                if job.frame.image:
                    self._deliver("image", camera.image(job.data, job.frame.stamp_ns))
                if job.frame.depth and depth_camera is not None:
                    self._deliver("depth", depth_camera.image(job.data, job.frame.stamp_ns))
                self._free.put(job.data)
        except BaseException as exc:  # a render or a publish failed: the sim stops with it
            self.error = exc
            log.error("render: the worker stopped: %r", exc)
        finally:
            for renderer in (camera, depth_camera):
                if renderer is not None:
                    renderer.close()
