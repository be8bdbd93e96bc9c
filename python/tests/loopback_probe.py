"""Run inside a fresh network namespace that has, besides loopback, a
dummy interface with the address 192.0.2.1 (TEST-NET-1) and a route to
8.8.8.8 through it: the node address Ray would pick on an ordinary host.
The dummy interface has no peer, so nothing sent there leaves the
namespace.

    loopback_probe.py campaign LOG OUT   # the campaign's own local Ray
    loopback_probe.py control TEMP       # Ray as ray.init starts it by default

Prints JSON: every listening TCP socket in the namespace while Ray is up
(`ss -H -ltnp`), and what Ray took as the node address.
"""

import json
import os
import secrets
import subprocess
import sys


def listeners():
    out = subprocess.run(["ss", "-H", "-ltnp"], capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        parts = line.split()
        # State Recv-Q Send-Q Local:Port Peer:Port Process
        rows.append({"local": parts[3], "process": " ".join(parts[5:])})
    return rows


def main():
    mode = sys.argv[1]
    seen = {}
    if mode == "campaign":
        from meshwatch import campaign

        def probe(ctx):
            import ray

            seen["listeners"] = listeners()
            seen["dashboard_url"] = getattr(ctx, "dashboard_url", None)
            seen["node_ip"] = ray.util.get_node_ip_address()

        log, out = sys.argv[2], sys.argv[3]
        seen["exit"] = campaign.main(
            [log, "--grid", "detector.tau=3,4", "--out", out, "--num-cpus", "1", "-q"],
            on_ray_up=probe,
        )
    else:
        temp = sys.argv[2]
        token = os.path.join(temp, "token")
        with open(token, "w") as f:
            f.write(secrets.token_hex(32))
        os.environ.update({"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": token,
                           "RAY_USAGE_STATS_ENABLED": "0"})
        import ray

        ctx = ray.init(address="local", num_cpus=1, include_dashboard=True,
                       dashboard_host="127.0.0.1", _temp_dir=temp, log_to_driver=False,
                       configure_logging=False, object_store_memory=256 << 20)
        seen["listeners"] = listeners()
        seen["dashboard_url"] = ctx.dashboard_url
        seen["node_ip"] = ray.util.get_node_ip_address()
        ray.shutdown()
    print(json.dumps(seen), flush=True)
    end_the_rest()


def end_the_rest():
    """Ends whatever is left in this private namespace (Ray's agents can
    outlive ray.shutdown() by minutes)."""
    import signal
    import time

    mine = os.readlink("/proc/self/ns/net")

    def others():
        pids = []
        for p in os.listdir("/proc"):
            if p.isdigit() and int(p) != os.getpid():
                try:
                    if os.readlink(f"/proc/{p}/ns/net") == mine:
                        pids.append(int(p))
                except OSError:
                    pass
        return pids

    for sig in (signal.SIGTERM, signal.SIGKILL):
        for p in others():
            try:
                os.kill(p, sig)
            except ProcessLookupError:
                pass
        deadline = time.time() + 5
        while others() and time.time() < deadline:
            time.sleep(0.2)


if __name__ == "__main__":
    main()
