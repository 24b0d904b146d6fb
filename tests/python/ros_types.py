"""ROS 2 Jazzy message layouts as cyclonedds-python IDL structs.

DDS type names follow the ROS 2 convention pkg::msg::dds_::Name_ (services:
pkg::srv::dds_::Name_Request_ / Name_Response_). @dataclass is required for
decoding nested structs.
"""
import dataclasses
import types
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, int64, sequence, uint8, uint32, uint64


def dds(pkg, kind, name):
    return f"{pkg}::{kind}::dds_::{name}_"


@dataclass
class Time(IdlStruct, typename=dds("builtin_interfaces", "msg", "Time")):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename=dds("std_msgs", "msg", "Header")):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class PointField(IdlStruct, typename=dds("sensor_msgs", "msg", "PointField")):
    name: str = ""
    offset: uint32 = 0
    datatype: uint8 = 0
    count: uint32 = 0


@dataclass
class PointCloud2(IdlStruct, typename=dds("sensor_msgs", "msg", "PointCloud2")):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    fields: sequence[PointField] = field(default_factory=list)
    is_bigendian: bool = False
    point_step: uint32 = 0
    row_step: uint32 = 0
    data: sequence[uint8] = field(default_factory=list)
    is_dense: bool = False


@dataclass
class Point(IdlStruct, typename=dds("geometry_msgs", "msg", "Point")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename=dds("geometry_msgs", "msg", "Quaternion")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename=dds("geometry_msgs", "msg", "Pose")):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename=dds("geometry_msgs", "msg", "PoseStamped")):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class Vector3(IdlStruct, typename=dds("geometry_msgs", "msg", "Vector3")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Wrench(IdlStruct, typename=dds("geometry_msgs", "msg", "Wrench")):
    force: Vector3 = field(default_factory=Vector3)
    torque: Vector3 = field(default_factory=Vector3)


@dataclass
class WrenchStamped(IdlStruct, typename=dds("geometry_msgs", "msg", "WrenchStamped")):
    header: Header = field(default_factory=Header)
    wrench: Wrench = field(default_factory=Wrench)


@dataclass
class Twist(IdlStruct, typename=dds("geometry_msgs", "msg", "Twist")):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class ToolState(IdlStruct, typename=dds("adaptive_sph", "msg", "ToolState")):
    header: Header = field(default_factory=Header)
    step: uint64 = 0
    sim_time: float64 = 0.0
    pose_stamp: Time = field(default_factory=Time)
    pose: Pose = field(default_factory=Pose)
    twist: Twist = field(default_factory=Twist)
    wrench: Wrench = field(default_factory=Wrench)
    wrench_filtered: Wrench = field(default_factory=Wrench)
    saturated: bool = False
    model_force: Vector3 = field(default_factory=Vector3)
    stiffness: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    damping: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    model_torque: Vector3 = field(default_factory=Vector3)
    torque_stiffness: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    torque_damping: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    model_valid: bool = False


@dataclass
class UInt32(IdlStruct, typename=dds("std_msgs", "msg", "UInt32")):
    data: uint32 = 0


@dataclass
class Float64(IdlStruct, typename=dds("std_msgs", "msg", "Float64")):
    data: float64 = 0.0


@dataclass
class KeyValue(IdlStruct, typename=dds("diagnostic_msgs", "msg", "KeyValue")):
    key: str = ""
    value: str = ""


@dataclass
class DiagnosticStatus(IdlStruct, typename=dds("diagnostic_msgs", "msg", "DiagnosticStatus")):
    level: uint8 = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename=dds("diagnostic_msgs", "msg", "DiagnosticArray")):
    header: Header = field(default_factory=Header)
    status: sequence[DiagnosticStatus] = field(default_factory=list)


@dataclass
class FluidState(IdlStruct, typename=dds("adaptive_sph", "msg", "FluidState")):
    header: Header = field(default_factory=Header)
    count: uint32 = 0
    target_count: uint32 = 0
    kernel_radius: float64 = 0.0
    stiffness: float64 = 0.0
    kinetic_energy: float64 = 0.0
    sum_v2: float64 = 0.0
    density_error_mean_pct: float64 = 0.0
    density_error_max_pct: float64 = 0.0
    compute_time: float64 = 0.0
    real_time_factor: float64 = 0.0
    transition_progress: float64 = 0.0
    sim_time: float64 = 0.0
    deadline_misses: uint64 = 0


@dataclass
class ParameterValue(IdlStruct, typename=dds("rcl_interfaces", "msg", "ParameterValue")):
    type: uint8 = 0
    bool_value: bool = False
    integer_value: int64 = 0
    double_value: float64 = 0.0
    string_value: str = ""
    byte_array_value: sequence[uint8] = field(default_factory=list)
    bool_array_value: sequence[bool] = field(default_factory=list)
    integer_array_value: sequence[int64] = field(default_factory=list)
    double_array_value: sequence[float64] = field(default_factory=list)
    string_array_value: sequence[str] = field(default_factory=list)


@dataclass
class Parameter(IdlStruct, typename=dds("rcl_interfaces", "msg", "Parameter")):
    name: str = ""
    value: ParameterValue = field(default_factory=ParameterValue)


@dataclass
class SetParametersResult(IdlStruct, typename=dds("rcl_interfaces", "msg", "SetParametersResult")):
    successful: bool = False
    reason: str = ""


@dataclass
class GetParameters_Request(IdlStruct, typename=dds("rcl_interfaces", "srv", "GetParameters_Request")):
    names: sequence[str] = field(default_factory=list)


@dataclass
class GetParameters_Response(IdlStruct, typename=dds("rcl_interfaces", "srv", "GetParameters_Response")):
    values: sequence[ParameterValue] = field(default_factory=list)


@dataclass
class SetParameters_Request(IdlStruct, typename=dds("rcl_interfaces", "srv", "SetParameters_Request")):
    parameters: sequence[Parameter] = field(default_factory=list)


@dataclass
class SetParameters_Response(IdlStruct, typename=dds("rcl_interfaces", "srv", "SetParameters_Response")):
    results: sequence[SetParametersResult] = field(default_factory=list)


@dataclass
class Trigger_Request(IdlStruct, typename=dds("std_srvs", "srv", "Trigger_Request")):
    structure_needs_at_least_one_member: uint8 = 0


@dataclass
class Trigger_Response(IdlStruct, typename=dds("std_srvs", "srv", "Trigger_Response")):
    success: bool = False
    message: str = ""


@dataclass
class GetParameterTypes_Request(IdlStruct, typename=dds("rcl_interfaces", "srv", "GetParameterTypes_Request")):
    names: sequence[str] = field(default_factory=list)


@dataclass
class GetParameterTypes_Response(IdlStruct, typename=dds("rcl_interfaces", "srv", "GetParameterTypes_Response")):
    types: sequence[uint8] = field(default_factory=list)


@dataclass
class SetParametersAtomically_Request(IdlStruct,
                                      typename=dds("rcl_interfaces", "srv", "SetParametersAtomically_Request")):
    parameters: sequence[Parameter] = field(default_factory=list)


@dataclass
class SetParametersAtomically_Response(IdlStruct,
                                       typename=dds("rcl_interfaces", "srv", "SetParametersAtomically_Response")):
    result: SetParametersResult = field(default_factory=SetParametersResult)


@dataclass
class ListParametersResult(IdlStruct, typename=dds("rcl_interfaces", "msg", "ListParametersResult")):
    names: sequence[str] = field(default_factory=list)
    prefixes: sequence[str] = field(default_factory=list)


@dataclass
class ListParameters_Request(IdlStruct, typename=dds("rcl_interfaces", "srv", "ListParameters_Request")):
    prefixes: sequence[str] = field(default_factory=list)
    depth: uint64 = 0


@dataclass
class ListParameters_Response(IdlStruct, typename=dds("rcl_interfaces", "srv", "ListParameters_Response")):
    result: ListParametersResult = field(default_factory=ListParametersResult)


@dataclass
class FloatingPointRange(IdlStruct, typename=dds("rcl_interfaces", "msg", "FloatingPointRange")):
    from_value: float64 = 0.0
    to_value: float64 = 0.0
    step: float64 = 0.0


@dataclass
class IntegerRange(IdlStruct, typename=dds("rcl_interfaces", "msg", "IntegerRange")):
    from_value: int64 = 0
    to_value: int64 = 0
    step: uint64 = 0


@dataclass
class ParameterDescriptor(IdlStruct, typename=dds("rcl_interfaces", "msg", "ParameterDescriptor")):
    name: str = ""
    type: uint8 = 0
    description: str = ""
    additional_constraints: str = ""
    read_only: bool = False
    dynamic_typing: bool = False
    floating_point_range: sequence[FloatingPointRange, 1] = field(default_factory=list)
    integer_range: sequence[IntegerRange, 1] = field(default_factory=list)


@dataclass
class DescribeParameters_Request(IdlStruct, typename=dds("rcl_interfaces", "srv", "DescribeParameters_Request")):
    names: sequence[str] = field(default_factory=list)


@dataclass
class DescribeParameters_Response(IdlStruct, typename=dds("rcl_interfaces", "srv", "DescribeParameters_Response")):
    descriptors: sequence[ParameterDescriptor] = field(default_factory=list)


@dataclass
class ParameterEvent(IdlStruct, typename=dds("rcl_interfaces", "msg", "ParameterEvent")):
    stamp: Time = field(default_factory=Time)
    node: str = ""
    new_parameters: sequence[Parameter] = field(default_factory=list)
    changed_parameters: sequence[Parameter] = field(default_factory=list)
    deleted_parameters: sequence[Parameter] = field(default_factory=list)


def typename_of(cls):
    """The DDS type name a class above was declared with."""
    return cls.__idl_typename__


def cyclone_form(cls):
    """`cls` as rmw_cyclonedds_cpp puts it on the wire: its
    cdds_request_header_t (rmw_cyclonedds_cpp/src/serdata.hpp:
    `typedef struct cdds_request_header { uint64_t guid; int64_t seq; }`),
    serialised in the CDR stream before the message, then the message's
    fields; the same DDS type name. Fields `cdds_guid`, `cdds_seq`."""
    fields = [("cdds_guid", uint64, field(default=0)), ("cdds_seq", int64, field(default=0))]
    for f in dataclasses.fields(cls):
        d = (field(default_factory=f.default_factory) if f.default_factory is not dataclasses.MISSING
             else field(default=f.default))
        fields.append((f.name, f.type, d))

    def body(ns):
        ns["__annotations__"] = {n: t for n, t, _ in fields}
        for n, _, d in fields:
            ns[n] = d
    c = types.new_class(cls.__name__ + "_Cdds", (IdlStruct,), {"typename": typename_of(cls)}, body)
    return dataclass(c)


def param_to_py(v):
    return {0: None, 1: v.bool_value, 2: v.integer_value, 3: v.double_value, 4: v.string_value,
            8: list(v.double_array_value), 9: list(v.string_array_value)}.get(v.type, ("type", v.type))
