"""Research: what one large ``sensor_msgs/Image`` costs a subscriber of the stack (issue 21).

Not part of the installed package: run from the repository root.

``python -m studies.dds_image_hop [--size 553000] [--messages 300] [--no-malloc-env] [--json]``

One rclpy publisher (this process) sends ``--messages`` Images of ``--size`` bytes at 30 Hz to one
subscriber (a child process), with the Fast DDS profile of the stack, and reports the
subscriber's CPU time and minor page faults per message and the hop (the header stamp, set just
before ``publish``, to the callback's start: p50 / p90 / p99). By default both run with the
stack's malloc settings (``gp3_ros.nodes.launcher.MALLOC_ENV``); ``--no-malloc-env`` leaves them
out, which is how the nodes ran before (docs/ros.md, "Fast DDS"). The subscriber's CPU includes
the executor's own cost per message (a 300-byte message shows it). A domain of its own.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

SUB_SECONDS_PAD = 8.0


def _subscriber(seconds: float) -> None:
    # rclpy: only in the processes of this study
    import resource

    import numpy as np
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    rclpy.init()
    node = Node(f"hop_sub_{os.getpid()}")
    hops: list[int] = []

    def on_image(msg) -> None:
        hops.append(time.time_ns() - (msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec))

    node.create_subscription(Image, "/gp3_study/image", on_image,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    end = time.time() + seconds
    while not hops and time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    faults0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    cpu0, n0 = time.process_time(), len(hops)
    while time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    n = max(len(hops) - n0, 1)
    hop = np.array(hops[20:]) / 1e6
    print(json.dumps({"messages": len(hops), "cpu_ms_per_message":
                      round((time.process_time() - cpu0) / n * 1e3, 3),
                      "page_faults_per_message":
                      round((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults0) / n, 1),
                      "hop_ms": [round(float(np.percentile(hop, q)), 2) for q in (50, 90, 99)]}),
          flush=True)
    node.destroy_node()
    rclpy.shutdown()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.dds_image_hop",
                                description=__doc__.split("\n")[0])
    p.add_argument("--size", type=int, default=553_000, help="image bytes (default 553000)")
    p.add_argument("--messages", type=int, default=300, help="messages (default 300)")
    p.add_argument("--no-malloc-env", action="store_true",
                   help="without the stack's malloc settings")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--subscriber", type=float, default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.subscriber is not None:
        _subscriber(a.subscriber)
        return 0

    from gp3_ros.nodes.launcher import MALLOC_ENV, stack_env

    env = stack_env()
    for key in MALLOC_ENV:
        if a.no_malloc_env:
            env.pop(key, None)
    env.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if os.environ.get("GP3_STUDY_CHILD") != "1":  # this process too runs with that environment
        env["GP3_STUDY_CHILD"] = "1"
        return subprocess.call([sys.executable, "-m", "studies.dds_image_hop"] + list(
            argv if argv is not None else sys.argv[1:]), env=env)

    import array

    import numpy as np
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    period = 1 / 30
    sub = subprocess.Popen([sys.executable, "-m", "studies.dds_image_hop", "--subscriber",
                            str(a.messages * period + SUB_SECONDS_PAD)], env=env,
                           stdout=subprocess.PIPE, text=True)
    rclpy.init()
    node = Node("hop_pub")
    pub = node.create_publisher(Image, "/gp3_study/image",
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    while pub.get_subscription_count() < 1:
        if sub.poll() is not None:
            raise SystemExit("the subscriber exited before it was matched")
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)
    data = array.array("B", bytes(a.size))
    publish_ms = []
    for _ in range(a.messages):
        msg = Image(height=1, width=a.size, encoding="mono8", step=a.size)
        msg.data = data
        t = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = t // 10 ** 9, t % 10 ** 9
        t0 = time.perf_counter()
        pub.publish(msg)
        publish_ms.append((time.perf_counter() - t0) * 1e3)
        time.sleep(period)
    out, _ = sub.communicate(timeout=SUB_SECONDS_PAD + 60)
    node.destroy_node()
    rclpy.shutdown()
    got = json.loads(out.strip().splitlines()[-1])
    got.update({"size": a.size, "malloc_env": not a.no_malloc_env,
                "publish_ms_p50": round(float(np.percentile(publish_ms[20:], 50)), 3),
                "load_average": round(os.getloadavg()[0], 2)})
    if a.json:
        print(json.dumps(got))
    else:
        print(f"{a.size} B, malloc env {'on' if got['malloc_env'] else 'off'}: subscriber "
              f"{got['cpu_ms_per_message']} ms CPU and {got['page_faults_per_message']} page "
              f"faults a message, hop p50/p90/p99 {got['hop_ms']} ms; load {got['load_average']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
