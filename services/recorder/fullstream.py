"""``tdacm run recorder.fullstream``: publish the full-rate stream (a stand-in for the sim).

1 kHz ``force/wrench`` and ``arm/cmd``, 100 Hz ``mocap/pose``, 30 Hz ``camera/image`` (45 KB
JPEG), stamped on the service clock; header sequences run 1, 2, 3, ... per topic, so a recording
of it can be checked for loss.
"""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from pydantic import Field

from schemas import arm_pb2, force_pb2
from services.recorder.synthetic import (
    IMAGE_HZ,
    POSE_HZ,
    arm_command,
    image,
    make_jpeg,
    pose,
    wrench,
)
from services.runtime import IMAGE_CACHE, Service, ServiceSettings, run_service

LINGER_NS = 500_000_000


class SyntheticSettings(ServiceSettings):
    """Publishes the full stream on the bus (a stand-in for the sim in recorder tests)."""

    duration_s: float = Field(0.0, ge=0.0, description="publish this long, then exit (0 = forever)")
    seed: int = 0
    reliable: bool = Field(True, description="BLOCK congestion control (False: the runtime's "
                                             "DROP default)")


class SyntheticStreamService(Service[SyntheticSettings]):
    name = "fullstream"
    settings_type = SyntheticSettings

    def setup(self) -> None:
        rng = np.random.default_rng(self.settings.seed)
        self.jpegs = [make_jpeg(rng) for _ in range(4)]
        # BLOCK congestion control: under CPU starvation the publisher waits instead of the
        # transport dropping, so a recording of this stream can be checked for zero loss
        rb = self.settings.reliable
        self.pubs = {
            "force/wrench": self.publisher("force/wrench", force_pb2.WrenchStamped,
                                           reliable_block=rb),
            "arm/cmd": self.publisher("arm/cmd", arm_pb2.ArmCommand, reliable_block=rb),
            "mocap/pose": self.publisher("mocap/pose", FrameTransforms, reliable_block=rb),
            "camera/image": self.publisher("camera/image", CompressedImage, reliable_block=rb,
                                           cache=IMAGE_CACHE),
        }
        self.k = 0
        self.t_start = self.clock.now_ns()
        self.n_img = 0
        self.done = False
        self.every(0.001, self.tick)

    def tick(self, now_ns: int) -> None:
        if self.done:
            if now_ns - self.t_done >= LINGER_NS:  # let the last samples leave first
                self.stop()
            return
        # catch up by stamps so that a late timer never lowers the rate
        while self.t_start + self.k * 1_000_000 <= now_ns:
            k = self.k
            t = self.t_start + k * 1_000_000
            if self.settings.duration_s and k >= self.settings.duration_s * 1000:
                self.done = True
                self.t_done = now_ns
                self.log.info("published %d ms of the full stream: stopping", k)
                return
            self.pubs["force/wrench"].put(wrench(t, k))
            self.pubs["arm/cmd"].put(arm_command(t, k))
            if k % (1000 // POSE_HZ) == 0:
                self.pubs["mocap/pose"].put(pose(t, k))
            if k * 1_000_000 >= (self.n_img * 1_000_000_000) // IMAGE_HZ:
                self.pubs["camera/image"].put(image(t, self.jpegs[self.n_img % 4]))
                self.n_img += 1
            self.k += 1


def main(argv: list[str] | None = None) -> int:
    return run_service(SyntheticStreamService, argv)
