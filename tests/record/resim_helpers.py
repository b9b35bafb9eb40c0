"""A small stamp-driven core used to test the resim engine (the real controller core is the
CONTROL engineer's): a first-order low-pass of the F/T force with dt from stamps, and the force
error against the latest reference, so that the result depends on the order of two inputs."""

from __future__ import annotations

from google.protobuf.message import Message

from schemas import controller_pb2, force_pb2


class WrenchFilter:
    name = "wrench_filter"
    input_topics = ("force/wrench", "controller/reference")
    output_topics = ("force/filtered", "controller/status")

    def __init__(self, tau_s: float = 0.02) -> None:
        self.tau_s = tau_s
        self.reset({})

    def reset(self, metadata: dict[str, dict[str, str]]) -> None:
        self.y: list[float] | None = None
        self.t_prev: int | None = None
        self.f_dn: float | None = None

    def feed(self, topic: str, msg: Message) -> list[tuple[str, Message]]:
        if topic == "controller/reference":
            self.f_dn = msg.f_dn  # type: ignore[attr-defined]
            return []
        w = msg.wrench  # type: ignore[attr-defined]
        x = [w.angular.x, w.angular.y, w.angular.z, w.linear.x, w.linear.y, w.linear.z]
        t = msg.header.stamp_ns  # type: ignore[attr-defined]
        if self.y is None or self.t_prev is None:
            self.y = x
        else:
            dt = (t - self.t_prev) * 1e-9
            a = dt / (self.tau_s + dt)
            self.y = [yi + a * (xi - yi) for xi, yi in zip(x, self.y, strict=True)]
        self.t_prev = t
        out = force_pb2.WrenchStamped()
        out.header.stamp_ns = t
        out.header.frame_id = "ft"
        (out.wrench.angular.x, out.wrench.angular.y, out.wrench.angular.z,
         out.wrench.linear.x, out.wrench.linear.y, out.wrench.linear.z) = self.y
        res: list[tuple[str, Message]] = [("force/filtered", out)]
        if self.f_dn is not None:
            st = controller_pb2.ControllerStatus(e_f=self.f_dn + self.y[5], f_n=-self.y[5],
                                                 mode="contact", law="lowpass")
            st.header.stamp_ns = t
            st.compute_ns = 12345  # timing: ignored by default
            res.append(("controller/status", st))
        return res


def same() -> WrenchFilter:
    return WrenchFilter()


def changed() -> WrenchFilter:
    return WrenchFilter(tau_s=0.021)
