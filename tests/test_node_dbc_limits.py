"""The plant's sensors and damper driver read ranges and cycle times from the DBC: a DBC that gives
none is refused when they are built, in one line naming the signal or message, not by a crash
in the middle of a run. Channel faults always carry their corner."""

import pytest

from can_dbc import dbc_path
from can_dbc.codec import Matrix
from sim_plant.closedloop.fault_specs import CurrentStuck, OpenLoad, OverTemp, ShortCircuit, parse_fault
from sim_plant.closedloop.node import DamperDriver, SensorNode

GOOD = dbc_path().read_text()


def _edit(old: str, new: str) -> str:
    assert old in GOOD, old  # the edit must apply, or the case tests nothing
    return GOOD.replace(old, new, 1)


#: case -> (DBC text, the part that refuses it, words the error must contain)
CASES = {
    "driver_without_coil_range": (
        _edit("CoilCurrentFL_A : 16|10@1+ (0.001,0) [0|1.023]", "CoilCurrentFL_A : 16|10@1+ (0.001,0) [0|0]"),
        DamperDriver,
        "DRV_Status.CoilCurrentFL_A no maximum",
    ),
    "driver_without_status_cycle": (
        _edit('BA_ "GenMsgCycleTime" BO_ 288 10;\n', ""),
        DamperDriver,
        "DRV_Status no cycle time",
    ),
    "driver_without_faults_cycle": (
        _edit('BA_ "GenMsgCycleTime" BO_ 289 100;\n', ""),
        DamperDriver,
        "DRV_Faults no cycle time",
    ),
    "sensors_without_velocity_range": (
        _edit(
            "BodyVelocity_mps : 16|16@1- (0.0001,0) [-3.2768|3.2767]",
            "BodyVelocity_mps : 16|16@1- (0.0001,0) [0|0]",
        ),
        SensorNode,
        "SNS_FL_Velocity.BodyVelocity_mps no minimum",
    ),
}


def _matrix(tmp_path, text: str) -> Matrix:
    path = tmp_path / "foreign.dbc"
    path.write_text(text)
    return Matrix(path)


@pytest.mark.parametrize("case", CASES)
def test_a_dbc_without_a_needed_range_or_cycle_time_is_refused_in_one_line(tmp_path, case):
    text, part, words = CASES[case]
    matrix = _matrix(tmp_path, text)
    with pytest.raises(ValueError) as exc:
        part(matrix=matrix)
    msg = str(exc.value)
    assert words in msg and "\n" not in msg


@pytest.mark.parametrize("case", CASES)
def test_the_other_part_takes_the_same_foreign_dbc(tmp_path, case):
    """Each edit touches one part only: the part that does not need the missing fact is built."""
    text, part, _ = CASES[case]
    other = SensorNode if part is DamperDriver else DamperDriver
    other(matrix=_matrix(tmp_path, text))


def test_a_copy_of_the_project_dbc_builds_both_parts(tmp_path):
    matrix = _matrix(tmp_path, GOOD)
    driver = DamperDriver(matrix=matrix)
    SensorNode(matrix=matrix)
    frames = driver.status_frames(0.0)
    assert [matrix.decode_message(m).name for m in frames] == ["DRV_Status", "DRV_Faults"]


@pytest.mark.parametrize("kind", [OpenLoad, ShortCircuit, OverTemp, CurrentStuck])
@pytest.mark.parametrize("corner", [0, 3])
def test_a_channel_fault_reports_its_corner_as_its_channel(kind, corner):
    assert kind(corner=corner).channel == corner


@pytest.mark.parametrize("kind", [OpenLoad, ShortCircuit, OverTemp, CurrentStuck])
@pytest.mark.parametrize("corner", [-1, 4])
def test_a_channel_fault_outside_the_four_corners_is_refused(kind, corner):
    with pytest.raises(ValueError, match="corner must be 0..3"):
        kind(corner=corner)


def test_a_channel_fault_without_a_corner_is_refused_before_its_channel_is_read():
    with pytest.raises(ValueError, match="needs a corner"):
        OpenLoad()


def test_an_unknown_fault_key_names_the_keys_the_kind_takes():
    with pytest.raises(ValueError) as exc:
        parse_fault("open_load:corner=1,volts=3")
    msg = str(exc.value)
    assert "unknown key 'volts' for open_load" in msg and "corner" in msg and "\n" not in msg
