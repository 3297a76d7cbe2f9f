"""Key expressions: one module builds and parses them all."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from proto import keys
from proto.errors import WireError


def test_all_keys_listed_and_versioned():
    ks = keys.all_keys(["A", "B"])
    assert ks == [
        "sim/v1/map", "sim/v1/clock",
        "v2v/v1/veh/A/scan", "v2v/v1/veh/A/occupied", "v2v/v1/veh/A/fdii", "v2v/v1/veh/A/cmd",
        "v2v/v1/veh/A/status", "v2v/v1/alive/A", "sim/v1/veh/A/lidar", "sim/v1/veh/A/state",
        "v2v/v1/veh/B/scan", "v2v/v1/veh/B/occupied", "v2v/v1/veh/B/fdii", "v2v/v1/veh/B/cmd",
        "v2v/v1/veh/B/status", "v2v/v1/alive/B", "sim/v1/veh/B/lidar", "sim/v1/veh/B/state",
    ]
    for k in ks[2:]:
        p = keys.parse_key(k)
        assert p.vehicle_id in ("A", "B")


@pytest.mark.parametrize("bad", ["A/B", "*", "", "x" * 33, "a$b", "a?b", "a#"])
def test_bad_vehicle_ids_rejected(bad):
    with pytest.raises(ValueError):
        keys.vehicle_key(bad, "scan")


@pytest.mark.parametrize("key", ["v2v/v2/veh/A/scan", "v2v/v1/veh/A/nope", "sim/v1/veh/A/cmd", "v2v/v1/alive",
                                 "v2v/v1/veh/*/scan"])
def test_foreign_keys_rejected(key):
    with pytest.raises(WireError):
        keys.parse_key(key)


def test_scan_query_round_trip():
    q = keys.ScanQuery(123456789, (-1.5, 2.0, 3.25, 4.0))
    assert keys.parse_scan_query(q.to_parameters()) == q
    assert keys.parse_scan_query("stamp=5") == keys.ScanQuery(5, None)


@pytest.mark.parametrize("bad", ["", "roi=1,2,3,4", "stamp=-1", "stamp=1;roi=1,2,3", "stamp=1;roi=3,0,1,1",
                                 "stamp=1;roi=nan,0,1,1", "stamp=1;stamp=2", "stamp=1;x=2", "stamp=1e3",
                                 "stamp=" + "9" * 30, "stamp=1;roi=" + "1," * 300])
def test_scan_query_rejects(bad):
    with pytest.raises(WireError) as e:
        keys.parse_scan_query(bad)
    assert e.value.cause == "params"


@settings(max_examples=2000, deadline=None)
@given(st.text(max_size=120))
def test_scan_query_parser_only_raises_wire_error(text):
    try:
        keys.parse_scan_query(text)
    except WireError:
        pass
