"""The WOMD ``Scenario`` protocol buffer schema, built in code (no protoc, no TensorFlow).

Field numbers follow ``shared/formats/womd.md``. Only what vgtraj reads or writes is declared; every
other field (lidar, boundaries, neighbours) is skipped by the parser as an unknown field. Enum-typed
fields are declared as ``int32`` (same varint wire format) so that unknown or future codes reach us
intact instead of being dropped by proto2's closed enums; the code tables live below as dicts.
"""

from __future__ import annotations

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

PACKAGE = "waymo.open_dataset"

F = descriptor_pb2.FieldDescriptorProto
OPT, REP = F.LABEL_OPTIONAL, F.LABEL_REPEATED

# message name -> [(field name, number, label, type, message type name or None)]
_MESSAGES: dict[str, list[tuple]] = {
    "MapPoint": [("x", 1, OPT, F.TYPE_DOUBLE, None), ("y", 2, OPT, F.TYPE_DOUBLE, None),
                 ("z", 3, OPT, F.TYPE_DOUBLE, None)],
    "ObjectState": [
        ("center_x", 2, OPT, F.TYPE_DOUBLE, None), ("center_y", 3, OPT, F.TYPE_DOUBLE, None),
        ("center_z", 4, OPT, F.TYPE_DOUBLE, None), ("length", 5, OPT, F.TYPE_FLOAT, None),
        ("width", 6, OPT, F.TYPE_FLOAT, None), ("height", 7, OPT, F.TYPE_FLOAT, None),
        ("heading", 8, OPT, F.TYPE_FLOAT, None), ("velocity_x", 9, OPT, F.TYPE_FLOAT, None),
        ("velocity_y", 10, OPT, F.TYPE_FLOAT, None), ("valid", 11, OPT, F.TYPE_BOOL, None),
    ],
    "Track": [("id", 1, OPT, F.TYPE_INT32, None), ("object_type", 2, OPT, F.TYPE_INT32, None),
              ("states", 3, REP, F.TYPE_MESSAGE, "ObjectState")],
    "TrafficSignalLaneState": [("lane", 1, OPT, F.TYPE_INT64, None), ("state", 2, OPT, F.TYPE_INT32, None),
                               ("stop_point", 3, OPT, F.TYPE_MESSAGE, "MapPoint")],
    "DynamicMapState": [("lane_states", 1, REP, F.TYPE_MESSAGE, "TrafficSignalLaneState")],
    "LaneCenter": [
        ("speed_limit_mph", 1, OPT, F.TYPE_DOUBLE, None), ("type", 2, OPT, F.TYPE_INT32, None),
        ("interpolating", 3, OPT, F.TYPE_BOOL, None), ("polyline", 8, REP, F.TYPE_MESSAGE, "MapPoint"),
        ("entry_lanes", 9, REP, F.TYPE_INT64, None), ("exit_lanes", 10, REP, F.TYPE_INT64, None),
    ],
    "RoadLine": [("type", 1, OPT, F.TYPE_INT32, None), ("polyline", 2, REP, F.TYPE_MESSAGE, "MapPoint")],
    "RoadEdge": [("type", 1, OPT, F.TYPE_INT32, None), ("polyline", 2, REP, F.TYPE_MESSAGE, "MapPoint")],
    "StopSign": [("lane", 1, REP, F.TYPE_INT64, None), ("position", 2, OPT, F.TYPE_MESSAGE, "MapPoint")],
    "Crosswalk": [("polygon", 1, REP, F.TYPE_MESSAGE, "MapPoint")],
    "SpeedBump": [("polygon", 1, REP, F.TYPE_MESSAGE, "MapPoint")],
    "Driveway": [("polygon", 1, REP, F.TYPE_MESSAGE, "MapPoint")],
    "MapFeature": [
        ("id", 1, OPT, F.TYPE_INT64, None), ("lane", 3, OPT, F.TYPE_MESSAGE, "LaneCenter"),
        ("road_line", 4, OPT, F.TYPE_MESSAGE, "RoadLine"), ("road_edge", 5, OPT, F.TYPE_MESSAGE, "RoadEdge"),
        ("stop_sign", 7, OPT, F.TYPE_MESSAGE, "StopSign"), ("crosswalk", 8, OPT, F.TYPE_MESSAGE, "Crosswalk"),
        ("speed_bump", 9, OPT, F.TYPE_MESSAGE, "SpeedBump"), ("driveway", 10, OPT, F.TYPE_MESSAGE, "Driveway"),
    ],
    "Scenario": [
        ("timestamps_seconds", 1, REP, F.TYPE_DOUBLE, None), ("tracks", 2, REP, F.TYPE_MESSAGE, "Track"),
        ("objects_of_interest", 4, REP, F.TYPE_INT32, None), ("scenario_id", 5, OPT, F.TYPE_STRING, None),
        ("sdc_track_index", 6, OPT, F.TYPE_INT32, None),
        ("dynamic_map_states", 7, REP, F.TYPE_MESSAGE, "DynamicMapState"),
        ("map_features", 8, REP, F.TYPE_MESSAGE, "MapFeature"), ("current_time_index", 10, OPT, F.TYPE_INT32, None),
    ],
}
_ONEOF_FIELDS = {"MapFeature": {"lane", "road_line", "road_edge", "stop_sign", "crosswalk", "speed_bump", "driveway"}}
_PACKED = {("LaneCenter", "entry_lanes"), ("LaneCenter", "exit_lanes")}

# Track.object_type
OBJECT_TYPES = {0: "TYPE_UNSET", 1: "TYPE_VEHICLE", 2: "TYPE_PEDESTRIAN", 3: "TYPE_CYCLIST", 4: "TYPE_OTHER"}
# TrafficSignalLaneState.state
SIGNAL_STATES = {0: "LANE_STATE_UNKNOWN", 1: "LANE_STATE_ARROW_STOP", 2: "LANE_STATE_ARROW_CAUTION",
                 3: "LANE_STATE_ARROW_GO", 4: "LANE_STATE_STOP", 5: "LANE_STATE_CAUTION", 6: "LANE_STATE_GO",
                 7: "LANE_STATE_FLASHING_STOP", 8: "LANE_STATE_FLASHING_CAUTION"}
# LaneCenter.type, named as ScenarioNet names them so both readers produce the same lane types
LANE_TYPES = {0: "LANE_UNKNOWN", 1: "LANE_FREEWAY", 2: "LANE_SURFACE_STREET", 3: "LANE_BIKE_LANE"}


def _file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    fdp = descriptor_pb2.FileDescriptorProto(name="vgtraj/womd_scenario.proto", package=PACKAGE, syntax="proto2")
    for name, fields in _MESSAGES.items():
        msg = fdp.message_type.add(name=name)
        oneof_names = _ONEOF_FIELDS.get(name, set())
        if oneof_names:
            msg.oneof_decl.add(name="feature_data")
        for fname, number, label, ftype, type_name in fields:
            fld = msg.field.add(name=fname, number=number, label=label, type=ftype)
            if type_name:
                fld.type_name = f".{PACKAGE}.{type_name}"
            if fname in oneof_names:
                fld.oneof_index = 0
            if (name, fname) in _PACKED:
                fld.options.packed = True
    return fdp


def _build_classes() -> dict[str, type]:
    pool = descriptor_pool.DescriptorPool()  # private pool: never clashes with a real waymo package
    pool.AddSerializedFile(_file_descriptor().SerializeToString())
    return {name: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{PACKAGE}.{name}"))
            for name in _MESSAGES}


MESSAGES = _build_classes()
ScenarioProto = MESSAGES["Scenario"]
