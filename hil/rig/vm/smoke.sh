#!/usr/bin/env bash
# hil/rig/vm/smoke.sh - smoke check of real SocketCAN, meant to run inside the VM:
#
#   bash hil/rig/vm/run.sh -- bash hil/rig/vm/smoke.sh
#   PYTHON=/path/to/venv/bin/python bash hil/rig/vm/run.sh -- bash hil/rig/vm/smoke.sh
#
# Checks: vcan0 exists and is up; python-can's socketcan interface sends a
# frame on one bus and receives it on a second one (and times the round
# trip), and send_periodic runs in the kernel (can-bcm); can-utils' cansend
# is captured by candump. Exits non-zero on failure.
# PYTHON selects the interpreter (default python3); it must have python-can.
set -euo pipefail

PYTHON=${PYTHON:-python3}
IFACE=${IFACE:-vcan0}
step() { printf '\n== %s\n' "$*"; }
fail() { echo "SMOKE FAIL: $*" >&2; exit 1; }

step "ip link show $IFACE"
ip link show "$IFACE" || fail "$IFACE does not exist"
ip link show "$IFACE" | grep -q 'UP' || fail "$IFACE is not up"

step "python-can socketcan round trip ($PYTHON)"
IFACE=$IFACE "$PYTHON" - <<'EOF' || fail "python-can round trip"
import os, time
import can

ch = os.environ["IFACE"]
t0 = time.perf_counter()
with can.Bus(interface="socketcan", channel=ch) as tx, \
        can.Bus(interface="socketcan", channel=ch) as rx:
    sent = can.Message(arbitration_id=0x123, data=[0xDE, 0xAD, 0xBE, 0xEF],
                       is_extended_id=False)
    tx.send(sent)
    got = rx.recv(timeout=5.0)
    assert got is not None, "no frame received within 5 s"
    print("received:", got)
    assert got.arbitration_id == sent.arbitration_id and got.data == sent.data, got
    # Round-trip timing: send on tx, wait for it on rx, repeated.
    n = 200
    t1 = time.perf_counter()
    for i in range(n):
        tx.send(can.Message(arbitration_id=0x100, data=[i & 0xFF], is_extended_id=False))
        m = rx.recv(timeout=5.0)
        assert m is not None and m.data[0] == i & 0xFF, m
    dt = (time.perf_counter() - t1) / n
    # Kernel-side cyclic sending (can-bcm): python-can's send_periodic.
    task = tx.send_periodic(can.Message(arbitration_id=0x200, data=[1, 2],
                                        is_extended_id=False), period=0.01)
    cyc = [rx.recv(timeout=5.0) for _ in range(5)]
    task.stop()
    assert all(m is not None and m.arbitration_id == 0x200 for m in cyc), cyc
    print(f"send_periodic ({type(task).__name__}): 5 cyclic frames received")
print(f"python-can {can.__version__}: {n} send/recv round trips, "
      f"{dt * 1e3:.3f} ms each; bus setup+first frame {(t1 - t0) * 1e3:.1f} ms")
EOF

step "cansend $IFACE 123#DEADBEEF | candump -n 1 $IFACE"
out=$(mktemp)
trap 'rm -f "$out"' EXIT
candump -n 1 -T 10000 "$IFACE" > "$out" &
dump=$!
# candump may not have bound its socket yet (the guest is slow): resend until
# it has caught one frame, for at most ~10 s.
for _ in $(seq 40); do
    cansend "$IFACE" 123#DEADBEEF
    sleep 0.25
    kill -0 "$dump" 2>/dev/null || break
done
wait "$dump" || fail "candump saw no frame"
cat "$out"
grep -q '123  *\[4\]  *DE AD BE EF' "$out" || fail "candump output did not show 123#DEADBEEF"

printf '\nSMOKE OK\n'
