"""DNG opcode lists: parse OpcodeList1/2/3 and decide what each opcode means for a region mean.

LibRaw applies none of them (the rawpy wheels have no DNG SDK), so the
GainMaps phones and GoPros write for their lens shading — and the
FixVignetteRadial of some converters — are applied by sunshade
(:mod:`sunshade.image.falloff`); opcodes that cannot change a region's mean
(bad-pixel fixes, TrimBounds) are listed as ignored; every other one that
could is named in a warning.

Opcode lists are big-endian whatever the TIFF's byte order:
``uint32 count``, then per opcode ``uint32 id, uint32 dng_version, uint32
flags, uint32 nbytes, params[nbytes]``.

References
----------
.. [1] Adobe, Digital Negative (DNG) Specification 1.7.1.0 (2023), ch. 7 "Opcode List Processing".
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

from sunshade.image.falloff import GainComponent, GainField, GainMap, RadialGain

__all__ = [
    "OPCODE_NAMES",
    "IGNORED_OPCODES",
    "Opcode",
    "OpcodeReport",
    "parse_opcode_list",
    "dng_gain_field",
]


OPCODE_NAMES = {
    1: "WarpRectilinear", 2: "WarpFisheye", 3: "FixVignetteRadial", 4: "FixBadPixelsConstant",
    5: "FixBadPixelsList", 6: "TrimBounds", 7: "MapTable", 8: "MapPolynomial", 9: "GainMap",
    10: "DeltaPerRow", 11: "DeltaPerColumn", 12: "ScalePerRow", 13: "ScalePerColumn",
    14: "WarpRectilinear2",
}


#: Opcodes that cannot change a region's mean: bad-pixel repair, and TrimBounds (it crops).
IGNORED_OPCODES = frozenset({4, 5, 6})


@dataclass(frozen=True)
class Opcode:
    """One opcode of a list.

    Attributes
    ----------
    list_number
        1, 2 or 3 (OpcodeList1/2/3).
    id
        Opcode ID (:data:`OPCODE_NAMES`).
    optional
        The flags' bit 0: a reader may skip it.
    params
        The parameter bytes.
    gain
        The parsed :class:`GainMap` (ID 9) or :class:`RadialGain` (ID 3), else None.
    """

    list_number: int
    id: int
    optional: bool
    params: bytes = field(repr=False)
    gain: GainMap | RadialGain | None = None

    @property
    def name(self) -> str:
        return OPCODE_NAMES.get(self.id, f"unknown opcode {self.id}")


def _gain_map(p: bytes) -> GainMap | None:
    if len(p) < 76:
        return None
    t, l, b, r = struct.unpack_from(">4i", p, 0)
    plane, planes, rp, cp = struct.unpack_from(">4I", p, 16)
    pv, ph = struct.unpack_from(">2I", p, 32)
    sv, sh, ov, oh = struct.unpack_from(">4d", p, 40)
    (mp,) = struct.unpack_from(">I", p, 72)
    if pv == 1:  # the SDK's rule for a one-point axis
        sv, ov = 1.0, 0.0
    if ph == 1:
        sh, oh = 1.0, 0.0
    n = pv * ph * mp
    if (min(planes, rp, cp, pv, ph, mp) < 1 or n > (1 << 24) or len(p) < 76 + 4 * n
            or not all(math.isfinite(v) for v in (sv, sh, ov, oh)) or sv <= 0 or sh <= 0):
        return None
    gains = np.frombuffer(p, ">f4", n, 76).astype(np.float64).reshape(pv, ph, mp)
    if not np.all(np.isfinite(gains)) or np.any(gains < 0):
        return None
    return GainMap(t, l, b, r, int(plane), int(planes), int(rp), int(cp), int(pv), int(ph), sv, sh, ov, oh, gains)


def _vignette_radial(p: bytes) -> RadialGain | None:
    if len(p) < 56:
        return None
    v = struct.unpack_from(">7d", p, 0)
    if not all(math.isfinite(x) for x in v):
        return None
    return RadialGain("dng", tuple(v[:5]), centre=(v[5], v[6]))


def parse_opcode_list(buf: bytes, list_number: int) -> list[Opcode]:
    """The opcodes of one list.

    Parameters
    ----------
    buf
        The tag's bytes (big-endian).
    list_number
        1, 2 or 3.

    Returns
    -------
    list of Opcode

    Raises
    ------
    ValueError
        The list is truncated or its sizes are inconsistent.
    """
    if len(buf) < 4:
        raise ValueError("opcode list shorter than its count")
    (count,) = struct.unpack_from(">I", buf, 0)
    if count > 4096:
        raise ValueError(f"opcode list declares {count} opcodes")
    pos, out = 4, []
    for _ in range(count):
        if pos + 16 > len(buf):
            raise ValueError("opcode list truncated")
        opid, _version, flags, nbytes = struct.unpack_from(">4I", buf, pos)
        pos += 16
        if pos + nbytes > len(buf):
            raise ValueError(f"opcode {opid} declares {nbytes} bytes past the end of the list")
        params = bytes(buf[pos:pos + nbytes])
        pos += nbytes
        gain = _gain_map(params) if opid == 9 else _vignette_radial(params) if opid == 3 else None
        out.append(Opcode(list_number, int(opid), bool(flags & 1), params, gain))
    return out


@dataclass(frozen=True)
class OpcodeReport:
    """What was done with a file's opcodes.

    Attributes
    ----------
    applied
        "OpcodeList2 GainMap x4 (gains 1.000-2.077)"-style lines [text].
    ignored
        Opcodes that cannot change a region mean [text].
    not_applied
        Opcodes that could and are not implemented (or were damaged) [text].
    field
        The :class:`GainField` of the applied gains, or None.
    """

    applied: tuple[str, ...] = ()
    ignored: tuple[str, ...] = ()
    not_applied: tuple[str, ...] = ()
    field: GainField | None = None

    def as_dict(self) -> dict:
        return {"applied": list(self.applied), "ignored": list(self.ignored),
                "not_applied": list(self.not_applied)}


def _summary(ops: list[Opcode]) -> list[str]:
    out: dict[tuple[int, str], list[Opcode]] = {}
    for op in ops:
        out.setdefault((op.list_number, op.name), []).append(op)
    lines = []
    for (n, name), group in out.items():
        text = f"OpcodeList{n} {name}" + (f" x{len(group)}" if len(group) > 1 else "")
        maps = [o.gain for o in group if isinstance(o.gain, GainMap)]
        if maps:
            lo = min(m.range()[0] for m in maps)
            hi = max(m.range()[1] for m in maps)
            text += f" (gains {lo:.3f}-{hi:.3f})"
        lines.append(text)
    return lines


def dng_gain_field(lists: dict[int, bytes], *, visible_origin: tuple[int, int], raw_shape: tuple[int, int],
                   active_area: tuple[int, int, int, int], cfa: bool,
                   has_linearization: bool = False) -> OpcodeReport:
    """The gain field of a DNG's GainMap and FixVignetteRadial opcodes, and what was left out.

    Parameters
    ----------
    lists
        {1|2|3: bytes} of the opcode lists (:attr:`sunshade.io.dngtags.DngInfo.opcode_lists`).
    visible_origin
        (top, left) of the decoded (visible) frame in the stored raw image
        [px] (LibRaw's ``sizes.top_margin``, ``left_margin``).
    raw_shape
        (height, width) of the stored raw image [px] (stage 1).
    active_area
        (top, left, bottom, right) of the ActiveArea [px] (stage 2 is this rectangle).
    cfa
        A CFA mosaic (stage 2 has one plane; OpcodeList3 acts per colour);
        False for LinearRaw (planes = colours throughout).
    has_linearization
        The file has a LinearizationTable: an OpcodeList1 gain acts before it,
        where a region mean cannot carry it.

    Returns
    -------
    OpcodeReport
    """
    applied: list[Opcode] = []
    ignored: list[Opcode] = []
    left_out: list[str] = []
    comps: list[GainComponent] = []
    top, left = visible_origin
    aa_t, aa_l, aa_b, aa_r = active_area
    stage2 = (aa_b - aa_t, aa_r - aa_l)
    for n in (1, 2, 3):
        if n not in lists:
            continue
        try:
            ops = parse_opcode_list(lists[n], n)
        except ValueError as exc:
            left_out.append(f"OpcodeList{n} unreadable ({exc})")
            continue
        for op in ops:
            if op.id in IGNORED_OPCODES:
                ignored.append(op)
                continue
            if op.id in (3, 9) and op.gain is None:
                left_out.append(f"OpcodeList{n} {op.name} (damaged parameters)")
                continue
            if op.id not in (3, 9) or (n == 1 and has_linearization):
                why = (" (acts before the LinearizationTable)" if op.id in (3, 9) else
                       " (geometry, after demosaic)" if op.id in (1, 2, 14) else "")
                left_out.append(f"OpcodeList{n} {op.name}{why}")
                continue
            if n == 1:
                comps.append(GainComponent(op.gain, (top, left), raw_shape, on_stored=True))
            elif n == 2:
                comps.append(GainComponent(op.gain, (top - aa_t, left - aa_l), stage2))
            else:
                comps.append(GainComponent(op.gain, (top - aa_t, left - aa_l), stage2, by_colour=True))
            applied.append(op)
    fld = GainField("gainmap", tuple(comps), "; ".join(_summary(applied)), cfa=cfa) if comps else None
    # Not-applied lines keep one entry per kind.
    seen: list[str] = []
    for s in left_out:
        if s not in seen:
            seen.append(s)
    return OpcodeReport(tuple(_summary(applied)), tuple(_summary(ignored)), tuple(seen), fld)
