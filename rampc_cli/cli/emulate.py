"""``rampc emulate``: a DYNAMIXEL servo bus on a pseudo-terminal (the emulator lives in
:mod:`rampc_cli.dxl.emulator`)."""

from __future__ import annotations

import math
import sys

import click

from rampc_cli.dxl.emulator import ServoBusEmulator, joint_angles_text
from rampc_cli.dxl.faults import parse_faults
from rampc_cli.dxl.xl430 import MODEL_NUMBER


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
def emulate():
    """Emulate a DYNAMIXEL servo bus on a pseudo-terminal (rehearse a hardware run)."""


@emulate.command()
@click.option("--faults", "faults", multiple=True, metavar="SPEC",
              help="Inject faults, e.g. 'drop:id=3,p=0.1;vanish:id=4,after=200' (repeatable; "
                   "kinds: drop, crc, late, vanish, overload; keys: id, p, after, count, "
                   "delay_ms, back_after).")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the fault draws (same seed, same faults).")
@click.option("--q0", type=str, default=None, metavar="RAD,RAD,...",
              help="Initial joint angles of servos 1-4 (or 1-5) in rad (default: the sleep "
                   "pose 0,-1.88,1.5,0.8, as the arm powers up).")
@click.option("--vibration", type=float, default=0.0, show_default=True,
              help="Servo vibration amplitude in rad (decaying; see rampc_cli/dxl/servo.py).")
@click.option("--quiet", "-q", is_flag=True, help="Print only the port path.")
def pincherx(faults, seed, q0, vibration, quiet):
    """Five XL430-W250 servos of a PincherX-100 (IDs 1-5) at 1 Mbps.

    Prints the pty path on the first line, then serves until Ctrl-C. Rehearse a
    hardware run against it:

    \b
        rampc emulate pincherx                 # -> /dev/pts/5, leave it running
        rampc run scenarios/pincherx_reach_hw.yaml --armed --set backend.port=/dev/pts/5
        rampc emulate pincherx --faults 'vanish:id=4,after=200'   # a cable coming loose

    Fault kinds: drop (reply lost), crc (reply corrupted), late (reply delay_ms late; the
    instructions themselves still execute on arrival),
    vanish (servo off the bus, power lost; back_after=N packets to return), overload
    (Hardware Error Status overload, torque off). Keys: id=3 or id=2+3 (default all),
    p (probability), after (packets seen first), count (max injections).
    """
    try:  # checked like a scenario: one line naming the option, exit 2
        fault_list = parse_faults(list(faults), seed, known_ids=range(1, 6))
    except ValueError as exc:
        click.echo(f"error: --faults: {exc}", err=True)
        sys.exit(2)
    try:
        q = [float(v) for v in q0.split(",")] if q0 else None
        if q is not None and len(q) == 4:
            q.append(0.0)  # the gripper
        if q is not None and len(q) != 5:
            raise ValueError(f"needs 4 or 5 angles (got {len(q)})")
        if q is not None and not all(math.isfinite(v) for v in q):
            raise ValueError("angles must be finite numbers of rad")
    except ValueError as exc:
        click.echo(f"error: --q0: {exc}", err=True)
        sys.exit(2)
    log = None if quiet else (lambda msg: click.echo(msg, err=True))
    emu = ServoBusEmulator(q0=q, faults=fault_list, seed=seed,
                           servo_params={"vibration": vibration} if vibration else None, log=log)
    import signal

    def _term(signum, frame):
        raise KeyboardInterrupt

    # explicit handlers, before the path is printed: a script's background job starts with
    # SIGINT ignored, and a caller may signal as soon as it has read the path
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _term)
    port = emu.open()
    click.echo(port)
    sys.stdout.flush()
    if not quiet:
        click.echo(f"emulating 5 XL430-W250 (model {MODEL_NUMBER}) with IDs 1-5 on {port}; "
                   f"joints {joint_angles_text(emu.servos)}", err=True)
        for f in fault_list:
            click.echo(f"fault: {f.describe()}", err=True)
        click.echo("Ctrl-C to stop", err=True)
    try:
        emu.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        if not quiet:
            click.echo(f"\nemulator stopped: {emu.summary()}", err=True)
        emu.close()


if __name__ == "__main__":  # python -m rampc_cli.cli.emulate pincherx
    emulate()
