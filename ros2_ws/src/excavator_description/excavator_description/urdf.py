"""The machine's URDF, generated from the one MJCF (no rclpy): the model stays single-sourced.

    from excavator_description.urdf import mjcf_to_urdf
    xml = mjcf_to_urdf()            # mjcf/excavator.xml -> URDF text, for /robot_description
    python -m excavator_description.urdf > excavator.urdf

The MJCF is compiled by MuJoCo, and the URDF is written from the compiled model, so that every
number is what the simulator runs: `fromto` capsules come out as a position, an orientation and
a half length, and default classes are applied.

* Each body becomes a link with its name, its inertial (mass, centre of mass, principal moments
  in the principal axes) and one visual and one collision element per geom (box, sphere,
  cylinder; a capsule becomes a cylinder and two spheres), coloured with the geom's rgba.
* Each body's joint becomes the URDF joint of the same name from the parent body to the body:
  its origin is the body's pose in its parent, its axis the MJCF axis (in the body frame, as in
  URDF). A hinge with a range is `revolute`, one without is `continuous`, a slide is
  `prismatic`; a body without a joint is welded (`fixed`). Limits: the range [rad, m], the
  actuator force range [N*m, N] and `<custom><numeric name="velocity_limit:JOINT">` [rad/s]
  (0 where the MJCF has none); dynamics: the joint damping and friction loss.
* Each site becomes a fixed frame of the same name on its body (`laser_upper`, `laser_lower`,
  `bucket_tip`), each camera a fixed frame `<camera>_optical` in the ROS optical convention
  (x right, y down, z forward; MuJoCo's camera looks along -z with y up, so y and z flip), the
  frames the sensors stamp their messages with (`stereo_left_optical`, `stereo_right_optical`).

URDF has no counterpart for MuJoCo's joint armature (reflected actuator inertia); it is left
out. The root body (base_link) is fixed to the world in the MJCF; the URDF's root is base_link,
and `base_pose()` gives its pose in the world for a `world` -> `base_link` transform.
"""
import math
from pathlib import Path
import sys
from typing import Dict, List, Optional, Tuple, Union
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from . import paths

# The ROS optical frame in MuJoCo's camera frame: columns x right, y down, z forward.
OPTICAL_FROM_MUJOCO = np.diag([1.0, -1.0, -1.0])
OPTICAL_SUFFIX = '_optical'
VELOCITY_LIMIT = 'velocity_limit:'
# A joint anchor this far [m] from its body's origin cannot be written as a URDF joint.
ANCHOR_TOL = 1e-9

PathLike = Union[str, Path]


def _f(value: float) -> str:
    """A number as URDF text: 12 significant digits, no negative zero."""
    v = float(value)
    if abs(v) < 1e-14:
        v = 0.0
    return f'{v:.12g}'


def _vec(values) -> str:
    return ' '.join(_f(v) for v in values)


def quat_to_matrix(quat_wxyz) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z), normalised first."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float) / np.linalg.norm(quat_wxyz)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def matrix_to_rpy(rot: np.ndarray) -> Tuple[float, float, float]:
    """URDF's roll, pitch, yaw [rad] of a rotation: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r = np.asarray(rot, dtype=float)
    cp = math.hypot(r[0, 0], r[1, 0])
    if cp > 1e-9:
        return (math.atan2(r[2, 1], r[2, 2]), math.atan2(-r[2, 0], cp),
                math.atan2(r[1, 0], r[0, 0]))
    # pitch = +-pi/2: only roll - yaw (or roll + yaw) is defined; put it all in roll.
    pitch = math.copysign(math.pi / 2.0, -r[2, 0])
    return math.atan2(-r[1, 2], r[1, 1]), pitch, 0.0


def matrix_to_quat_xyzw(rot: np.ndarray) -> Tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation matrix, w >= 0 (geometry_msgs' order)."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=float).reshape(9))
    if q[0] < 0.0:
        q = -q
    return float(q[1]), float(q[2]), float(q[3]), float(q[0])


def _origin(parent: ET.Element, pos, rot: np.ndarray) -> None:
    ET.SubElement(parent, 'origin', xyz=_vec(pos), rpy=_vec(matrix_to_rpy(rot)))


def _color_name(rgba) -> str:
    return 'rgba_' + '_'.join(f'{c:.3g}' for c in rgba)


def _shapes(model: mujoco.MjModel, g: int) -> List[Tuple[str, Dict[str, str], np.ndarray,
                                                         np.ndarray]]:
    """The URDF shapes of geom g: (tag, attributes, position, rotation) in its body's frame."""
    kind = int(model.geom_type[g])
    size = model.geom_size[g]
    pos = model.geom_pos[g].copy()
    rot = quat_to_matrix(model.geom_quat[g])
    t = mujoco.mjtGeom
    if kind == t.mjGEOM_BOX:
        return [('box', {'size': _vec(2.0 * size[:3])}, pos, rot)]
    if kind == t.mjGEOM_SPHERE:
        return [('sphere', {'radius': _f(size[0])}, pos, rot)]
    if kind == t.mjGEOM_CYLINDER:
        return [('cylinder', {'radius': _f(size[0]), 'length': _f(2.0 * size[1])}, pos, rot)]
    if kind == t.mjGEOM_CAPSULE:
        # MuJoCo's capsule and cylinder both lie along the geom's z, as URDF's cylinder does.
        axis = rot[:, 2] * size[1]
        return [('cylinder', {'radius': _f(size[0]), 'length': _f(2.0 * size[1])}, pos, rot),
                ('sphere', {'radius': _f(size[0])}, pos + axis, rot),
                ('sphere', {'radius': _f(size[0])}, pos - axis, rot)]
    name = model.geom(g).name or f'#{g}'
    raise ValueError(f'geom {name} has MuJoCo type {t(kind).name}, which mjcf_to_urdf does not '
                     'write as URDF; use a box, sphere, cylinder or capsule, or add the type')


def _add_geoms(link: ET.Element, model: mujoco.MjModel, body: int) -> None:
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body:
            continue
        name = model.geom(g).name or f'{model.body(body).name}_geom{g}'
        rgba = [float(c) for c in model.geom_rgba[g]]  # float32 in MuJoCo: 4 digits are all
        collides = bool(model.geom_contype[g] or model.geom_conaffinity[g])
        shapes = _shapes(model, g)
        for i, (tag, attrs, pos, rot) in enumerate(shapes):
            part = name if len(shapes) == 1 else f'{name}_{i}'
            visual = ET.SubElement(link, 'visual', name=part)
            _origin(visual, pos, rot)
            ET.SubElement(ET.SubElement(visual, 'geometry'), tag, attrs)
            material = ET.SubElement(visual, 'material', name=_color_name(rgba))
            ET.SubElement(material, 'color', rgba=' '.join(f'{c:.4g}' for c in rgba))
            if collides:
                collision = ET.SubElement(link, 'collision', name=part)
                _origin(collision, pos, rot)
                ET.SubElement(ET.SubElement(collision, 'geometry'), tag, attrs)


def _add_inertial(link: ET.Element, model: mujoco.MjModel, body: int) -> None:
    mass = float(model.body_mass[body])
    if mass <= 0.0:
        return
    inertial = ET.SubElement(link, 'inertial')
    _origin(inertial, model.body_ipos[body], quat_to_matrix(model.body_iquat[body]))
    ET.SubElement(inertial, 'mass', value=_f(mass))
    ixx, iyy, izz = model.body_inertia[body]
    ET.SubElement(inertial, 'inertia', ixx=_f(ixx), ixy='0', ixz='0', iyy=_f(iyy), iyz='0',
                  izz=_f(izz))


def _velocity_limits(model: mujoco.MjModel) -> Dict[str, float]:
    out = {}
    for n in range(model.nnumeric):
        name = model.numeric(n).name
        if name.startswith(VELOCITY_LIMIT):
            out[name[len(VELOCITY_LIMIT):]] = float(model.numeric(n).data[0])
    return out


def _effort_limit(model: mujoco.MjModel, j: int) -> float:
    if model.jnt_actfrclimited[j]:
        return float(np.max(np.abs(model.jnt_actfrcrange[j])))
    best = 0.0
    for a in range(model.nu):
        if (model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                and model.actuator_trnid[a, 0] == j):
            best = max(best, float(np.max(np.abs(model.actuator_ctrlrange[a]))
                                   * abs(model.actuator_gear[a, 0])))
    return best


def _add_joint(robot: ET.Element, model: mujoco.MjModel, body: int,
               velocity: Dict[str, float]) -> None:
    parent = model.body(int(model.body_parentid[body])).name
    child = model.body(body).name
    pos, rot = model.body_pos[body], quat_to_matrix(model.body_quat[body])
    njnt = int(model.body_jntnum[body])
    if njnt == 0:
        joint = ET.SubElement(robot, 'joint', name=f'{child}_fixed', type='fixed')
        _origin(joint, pos, rot)
        ET.SubElement(joint, 'parent', link=parent)
        ET.SubElement(joint, 'child', link=child)
        return
    if njnt > 1:
        raise ValueError(f'body {child} has {njnt} joints; a URDF link has one')
    j = int(model.body_jntadr[body])
    name = model.joint(j).name
    kind = int(model.jnt_type[j])
    t = mujoco.mjtJoint
    if kind not in (t.mjJNT_HINGE, t.mjJNT_SLIDE):
        raise ValueError(f'joint {name} is a MuJoCo {t(kind).name} joint; URDF has only '
                         'hinges, slides and welds')
    if np.linalg.norm(model.jnt_pos[j]) > ANCHOR_TOL:
        raise ValueError(f'joint {name} is anchored at {model.jnt_pos[j].tolist()} in body '
                         f'{child}, not at its origin; URDF puts the joint at the child frame')
    limited = bool(model.jnt_limited[j])
    if kind == t.mjJNT_SLIDE:
        urdf_type = 'prismatic'
    else:
        urdf_type = 'revolute' if limited else 'continuous'
    if urdf_type == 'prismatic' and not limited:
        raise ValueError(f'slide joint {name} has no range; a URDF prismatic joint needs one')
    joint = ET.SubElement(robot, 'joint', name=name, type=urdf_type)
    _origin(joint, pos, rot)
    ET.SubElement(joint, 'parent', link=parent)
    ET.SubElement(joint, 'child', link=child)
    axis = model.jnt_axis[j] / np.linalg.norm(model.jnt_axis[j])
    ET.SubElement(joint, 'axis', xyz=_vec(axis))
    limit = {'effort': _f(_effort_limit(model, j)), 'velocity': _f(velocity.get(name, 0.0))}
    if limited:
        limit.update(lower=_f(model.jnt_range[j, 0]), upper=_f(model.jnt_range[j, 1]))
    ET.SubElement(joint, 'limit', limit)
    dof = int(model.jnt_dofadr[j])
    ET.SubElement(joint, 'dynamics', damping=_f(model.dof_damping[dof]),
                  friction=_f(model.dof_frictionloss[dof]))


def _add_frame(robot: ET.Element, names: set, parent: str, child: str, pos,
               rot: np.ndarray) -> None:
    if child in names:
        raise ValueError(f'the frame {child} would be a second link of that name')
    names.add(child)
    ET.SubElement(robot, 'link', name=child)
    joint = ET.SubElement(robot, 'joint', name=f'{child}_joint', type='fixed')
    _origin(joint, pos, rot)
    ET.SubElement(joint, 'parent', link=parent)
    ET.SubElement(joint, 'child', link=child)


def load_model(mjcf_path: Optional[PathLike] = None) -> mujoco.MjModel:
    """The compiled MJCF (default: paths.model_path(), mjcf/excavator.xml)."""
    path = Path(mjcf_path) if mjcf_path is not None else paths.model_path()
    return mujoco.MjModel.from_xml_path(str(path))


def _root(model: mujoco.MjModel) -> int:
    roots = [b for b in range(1, model.nbody) if model.body_parentid[b] == 0]
    if len(roots) != 1:
        raise ValueError(f'expected one body under the worldbody, got '
                         f'{[model.body(b).name for b in roots]}')
    if model.body_jntnum[roots[0]]:
        raise ValueError(f'the root body {model.body(roots[0]).name} has a joint; the URDF '
                         'root must be welded to the world')
    return roots[0]


def mjcf_to_urdf(mjcf_path: Optional[PathLike] = None, robot_name: Optional[str] = None) -> str:
    """Return the URDF text of an MJCF machine (default: mjcf/excavator.xml); see the module.

    Raises ValueError, with the element and the reason, for what URDF cannot express: several
    bodies under the worldbody, a body with several joints, ball or free joints, a joint not at
    its body's origin, geoms other than boxes, spheres, cylinders and capsules.
    """
    model = load_model(mjcf_path)
    root = _root(model)
    name = robot_name or model.names[:model.names.index(b'\0')].decode() or 'robot'
    robot = ET.Element('robot', name=name)
    robot.append(ET.Comment(' Generated from the MJCF by excavator_description.urdf '
                            '(mjcf_to_urdf); edit the MJCF, not this. '))
    velocity = _velocity_limits(model)
    names = set()
    for body in range(root, model.nbody):  # parents come before children; all under root
        bname = model.body(body).name
        if bname in names:
            raise ValueError(f'two bodies are named {bname}')
        names.add(bname)
        link = ET.SubElement(robot, 'link', name=bname)
        _add_inertial(link, model, body)
        _add_geoms(link, model, body)
        if body != root:
            _add_joint(robot, model, body, velocity)
    for s in range(model.nsite):
        body = int(model.site_bodyid[s])
        _add_frame(robot, names, model.body(body).name, model.site(s).name, model.site_pos[s],
                   quat_to_matrix(model.site_quat[s]))
    for c in range(model.ncam):
        body = int(model.cam_bodyid[c])
        rot = quat_to_matrix(model.cam_quat[c]) @ OPTICAL_FROM_MUJOCO
        _add_frame(robot, names, model.body(body).name, model.camera(c).name + OPTICAL_SUFFIX,
                   model.cam_pos[c], rot)
    ET.indent(robot, space='  ')
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode') + '\n'


def base_pose(mjcf_path: Optional[PathLike] = None) -> Tuple[Tuple[float, float, float],
                                                             Tuple[float, float, float, float]]:
    """The root body's (base_link's) pose in the world: position [m], quaternion (x, y, z, w)."""
    model = load_model(mjcf_path)
    root = _root(model)
    pos = tuple(float(v) for v in model.body_pos[root])
    return pos, matrix_to_quat_xyzw(quat_to_matrix(model.body_quat[root]))


def main(argv: Optional[List[str]] = None) -> int:
    """Print the URDF of an MJCF file (default: the machine's) to stdout."""
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ('-h', '--help'):
        print('usage: python -m excavator_description.urdf [MJCF]  (prints the URDF)')
        return 0
    sys.stdout.write(mjcf_to_urdf(argv[0] if argv else None))
    return 0


if __name__ == '__main__':
    sys.exit(main())
