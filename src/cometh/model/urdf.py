"""Export of the body model as URDF, for Pinocchio and standard robotics tools.

Each segment becomes a link; a segment with k DOFs is entered through a chain of k
revolute joints separated by massless intermediate links ``<segment>_dof<i>``; each
landmark becomes a link ``lm_<name>`` on a fixed joint. Lengths are in metres for a
given stature. Velocity limits in URDF are symmetric, so ``velocity`` is the larger
magnitude of the two one-sided limits; the model file keeps both.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from cometh.model.definition import ModelDefinition

__all__ = ["landmark_link", "to_urdf"]

_INERTIAL = (
    '    <inertial><mass value="0.001"/>'
    '<inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>'
)


def landmark_link(name: str) -> str:
    """URDF link (and Pinocchio frame) name of landmark ``name``."""
    return f"lm_{name}"


def _xyz(v: tuple[float, float, float] | list[float], scale: float) -> str:
    return " ".join(f"{scale * c:.9g}" for c in v)


def to_urdf(definition: ModelDefinition, height_m: float = 1.75) -> str:
    """The URDF text of ``definition`` at stature ``height_m`` (metres), root link first.

    The root (``pelvis``) carries no joint: a floating base is added by the consumer
    (Pinocchio: ``buildModelFromXML(text, JointModelFreeFlyer())``).
    """
    dofs = {d.name: d for d in definition.dofs}
    out = [f'<?xml version="1.0"?>\n<robot name={quoteattr(definition.name)}>']
    for seg in definition.segments:
        names = [f"{seg.name}_dof{i}" for i in range(1, len(seg.dofs))] + [seg.name]
        if seg.parent is None:  # the root: a link only, the floating base is external
            names = [seg.name]
        for link in names:
            out.append(f"  <link name={quoteattr(link)}>\n{_INERTIAL}\n  </link>")
        parent = seg.parent
        for i, (dof_name, child) in enumerate(zip(seg.dofs, names, strict=seg.parent is not None)):
            d = dofs[dof_name]
            origin = _xyz(seg.origin, height_m) if i == 0 else "0 0 0"
            vel = max(abs(d.velocity_lower_radps), abs(d.velocity_upper_radps))
            out.append(
                f'  <joint name={quoteattr(dof_name)} type="revolute">\n'
                f"    <parent link={quoteattr(str(parent))}/><child link={quoteattr(child)}/>\n"
                f'    <origin xyz="{origin}" rpy="0 0 0"/><axis xyz="{_xyz(d.axis, 1.0)}"/>\n'
                f'    <limit lower="{d.lower_rad:.9g}" upper="{d.upper_rad:.9g}" '
                f'velocity="{vel:.9g}" effort="1000"/>\n  </joint>'
            )
            parent = child
    for lm in definition.landmarks:
        link = landmark_link(lm.name)
        out.append(f"  <link name={quoteattr(link)}>\n{_INERTIAL}\n  </link>")
        out.append(
            f'  <joint name={quoteattr(link + "_joint")} type="fixed">\n'
            f"    <parent link={quoteattr(lm.segment)}/><child link={quoteattr(link)}/>\n"
            f'    <origin xyz="{_xyz(lm.offset, height_m)}" rpy="0 0 0"/>\n  </joint>'
        )
    out.append("</robot>\n")
    return "\n".join(out)
