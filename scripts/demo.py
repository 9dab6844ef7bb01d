"""`make demo`: bring up the SIL MiniCity on a private ROS master and report what ran.

Until the full city exists this starts a real ROS master, launches every system launch file that
exists under launch/ (SIL by default), lists the nodes and topics it saw, and shuts down cleanly.
"""
import sys
import time
from pathlib import Path

from minicity_ros import ROOT, RosSession


def main() -> int:
    session = RosSession()
    print(f"[demo] ROS master at {session.uri} (logs in {session.tmp})")
    try:
        sil = ROOT / "launch" / "sil.launch"
        if sil.exists():
            session.launch(sil, cars=2)
            session.wait_for_topic("/vrpn_client_node/car1/pose", timeout=60)
            time.sleep(5)
        out = session.run(["rosnode", "list"]).stdout.split()
        topics = session.run(["rostopic", "list"]).stdout.split()
        print(f"[demo] nodes running: {', '.join(out)}")
        print(f"[demo] topics: {len(topics)}: {', '.join(topics[:20])}")
        session.check_alive()
    finally:
        session.close()
    print("[demo] done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
