"""Flight card: parameters. Full download, read by name and index, set, restart, read back.

PX4 flavour (mavlink_compat.md §6): dense stable indices with a constant param_count, integers
bytewise in the float field, PARAM_SET always echoed with PARAM_VALUE, values persisted to
the --params file and loaded again at start.
"""
import math

from pymavlink import mavutil

from harness import gcs
from harness.vehicle import Vehicle

M = mavutil.mavlink

# Parameters every PX4 ground station reads (QGC's "vehicle set up" check and MAVSDK take-off).
EXPECTED = {
    "SYS_AUTOSTART": (52000, M.MAV_PARAM_TYPE_INT32),
    "MAV_SYS_ID": (1, M.MAV_PARAM_TYPE_INT32),
    "MIS_TAKEOFF_ALT": (2.5, M.MAV_PARAM_TYPE_REAL32),
    "COM_OF_LOSS_T": (1.0, M.MAV_PARAM_TYPE_REAL32),
}


def test_full_parameter_download(stack, vehicle):
    """Every index 0..param_count-1 exactly once, one param_count, unique names, known defaults."""
    table = gcs.download_params(vehicle, retry_missing=False)
    assert table.count is not None and table.count > 20, "no parameter list"
    assert table.counts_seen == {table.count}, f"param_count changed: {table.counts_seen}"
    # Over loopback nothing is lost: the plain PARAM_REQUEST_LIST stream must be complete
    # without PARAM_REQUEST_READ repairs, and not repeat itself.
    assert table.missing() == [], f"indices never sent: {table.missing()[:10]}"
    assert table.duplicates == 0
    assert set(table.by_index) == set(range(table.count))
    names = [n for n, _, _ in table.by_index.values()]
    assert len(set(names)) == len(names), "duplicate parameter names"
    assert all(0 < len(n) <= 16 for n in names)
    by_name = table.by_name()
    for name, (value, ptype) in EXPECTED.items():
        assert name in by_name, f"{name} missing"
        got, gtype, _ = by_name[name]
        assert gtype == ptype, f"{name}: type {gtype}, want {ptype}"
        if ptype == M.MAV_PARAM_TYPE_REAL32:
            assert math.isclose(got, value, rel_tol=1e-6), f"{name} = {got}"
        elif name != "MAV_SYS_ID":
            assert got == value, f"{name} = {got} (bytewise decode)"
    for name, (value, ptype, index) in by_name.items():
        if ptype == M.MAV_PARAM_TYPE_REAL32:
            assert math.isfinite(value), f"{name} is not finite"

    # Read back by name (index -1) and by index: same index, same value.
    name = "MIS_TAKEOFF_ALT"
    value, _, index = by_name[name]
    m = gcs.read_param(vehicle, name)
    assert m is not None and m.param_index == index and m.param_value == value
    m = gcs.read_param_index(vehicle, index)
    assert m is not None and gcs.param_id(m) == name and m.param_count == table.count


def test_param_set_survives_restart(stack, vehicle):
    """Set a float and an int, see the echo, restart the autopilot, read both back."""
    float_name, float_value = "MPC_XY_CRUISE", 3.75        # default 5.0, range 0..20
    int_name, int_value = "NAV_DLL_ACT", 1                 # default 0 (disabled) → 1 (Hold)

    m = gcs.set_param(vehicle, float_name, float_value, M.MAV_PARAM_TYPE_REAL32)
    assert m is not None, "PARAM_SET not echoed"
    assert m.param_type == M.MAV_PARAM_TYPE_REAL32 and m.param_value == float_value
    m = gcs.set_param(vehicle, int_name, int_value, M.MAV_PARAM_TYPE_INT32)
    assert m is not None and m.param_type == M.MAV_PARAM_TYPE_INT32
    assert gcs.decode_param(m.param_value, m.param_type) == int_value

    # Out of range, NaN, infinite: refused, answered with the unchanged value (not silence).
    for bad in (1000.0, float("nan"), float("inf")):
        m = gcs.set_param(vehicle, float_name, bad, M.MAV_PARAM_TYPE_REAL32)
        assert m is not None, f"PARAM_SET {bad} not answered"
        assert m.param_value == float_value, f"PARAM_SET {bad} changed the value"

    # The file holds the new values (written atomically before the restart).
    text = stack.params_file.read_text()
    assert float_name in text and int_name in text

    stack.autopilot.stop()
    assert not stack.autopilot.alive()
    stack.start_autopilot()
    vehicle.wait_heartbeat(timeout=20)
    for name, want in ((float_name, float_value), (int_name, int_value)):
        m = gcs.read_param(vehicle, name, timeout=5)
        assert m is not None, f"{name} unreadable after restart"
        assert gcs.decode_param(m.param_value, m.param_type) == want, \
            f"{name} = {gcs.decode_param(m.param_value, m.param_type)} after restart"
    # An untouched parameter still has its default.
    m = gcs.read_param(vehicle, "MIS_TAKEOFF_ALT")
    assert m is not None and math.isclose(m.param_value, 2.5, rel_tol=1e-6)



def test_empty_parameter_file_is_an_empty_table(stack_factory):
    """`touch params.toml`: the autopilot starts on the defaults without calling the file
    corrupt, a set is saved over it and survives a restart (issue 16: an empty file used to
    block every save)."""
    stack = stack_factory(speed_factor="5")
    stack.params_file.parent.mkdir(parents=True, exist_ok=True)
    stack.params_file.write_text("")
    stack.start()
    v = Vehicle(stack.ports.api_remote)
    try:
        v.wait_heartbeat(timeout=30)
        log = stack.autopilot.log_text()
        assert "unusable" not in log and "corrupt" not in log, log
        m = gcs.set_param(v, "MPC_XY_CRUISE", 3.75, M.MAV_PARAM_TYPE_REAL32)
        assert m is not None and m.param_value == 3.75, "set refused or not echoed"
        assert "MPC_XY_CRUISE = 3.75" in stack.params_file.read_text()
        stack.autopilot.stop()
        stack.start_autopilot()
        v.wait_heartbeat(timeout=20)
        m = gcs.read_param(v, "MPC_XY_CRUISE")
        assert m is not None and m.param_value == 3.75
    finally:
        v.close()
