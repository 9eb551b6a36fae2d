"""Fast protobuf encoders generated from the message descriptors (the hot path of recording).

The generated classes spend ~8-10 us building and serializing one of our small messages, and
the sim writes five per control period. Our messages are flat: scalars, fixed-length packed
doubles, a few strings and varints, one nested Header. For a given shape (the length of each
repeated field), every numeric field goes through ONE precompiled struct.pack, tags included,
and the rest is concatenated: the same wire format in ~1-2 us. Every field is written, zero
or not (proto3 readers accept explicit defaults), so the bytes have a fixed layout.
`tests/test_fastpb.py` checks each message type against the generated classes.

    encode = encoder(PlantState, q=4, qd=4, ...)   # lengths of the repeated fields
    payload = encode(header_bytes, q, qd, ...)     # positional, in descriptor field order
"""
from __future__ import annotations

import struct
from typing import Callable

from google.protobuf.descriptor import FieldDescriptor as FD
from google.protobuf.message import Message

_SMALL = [bytes((i,)) for i in range(128)]
_VARINT_TYPES = (FD.TYPE_INT64, FD.TYPE_UINT64, FD.TYPE_INT32, FD.TYPE_UINT32, FD.TYPE_BOOL, FD.TYPE_ENUM)


def varint(value: int) -> bytes:
    if 0 <= value < 128:
        return _SMALL[value]
    if value < 0:
        value += 1 << 64  # int64 negatives: ten-byte two's complement
    out = bytearray()
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _tag(number: int, wire_type: int) -> bytes:
    return varint((number << 3) | wire_type)


def _repeated(field) -> bool:
    return bool(field.is_repeated)


class EncoderShapeError(TypeError):
    """The encoder's declaration does not fit the message (a programming error)."""


def encoder(message_class: type[Message], **lengths: int) -> Callable[..., bytes]:
    """An encoder taking every field in descriptor order; a nested message as its encoded bytes.

    Repeated doubles need their fixed length in `lengths`; repeated varints are variable.
    """
    desc = message_class.DESCRIPTOR
    unknown = set(lengths) - {f.name for f in desc.fields}
    if unknown:
        raise EncoderShapeError(f"{desc.full_name}: no fields {sorted(unknown)}")
    fmt = "<"
    pack_args: list[str] = []
    tail: list[str] = []  # variable-length parts, appended after the fixed block
    env: dict = {"_v": varint, "_S": _SMALL}
    args = []
    for f in desc.fields:
        a = f"a_{f.name}"
        args.append(a)
        t = f"t_{f.name}"
        if f.type == FD.TYPE_DOUBLE and _repeated(f):
            if f.name not in lengths:
                raise EncoderShapeError(f"{desc.full_name}.{f.name}: give its length")
            n = lengths[f.name]
            tag_len = _tag(f.number, 2) + varint(8 * n)
            env[t] = tag_len
            fmt += f"{len(tag_len)}s{n}d"
            pack_args += [t, f"*{a}"]
        elif f.type == FD.TYPE_DOUBLE:
            env[t] = _tag(f.number, 1)
            fmt += f"{len(env[t])}sd"
            pack_args += [t, a]
        elif f.type in _VARINT_TYPES and _repeated(f):
            env[t] = _tag(f.number, 2)
            tail.append(f"_b = b''.join([_v(int(x)) for x in {a}]); parts.append({t} + _v(len(_b)) + _b)")
        elif f.type in _VARINT_TYPES:
            env[t] = _tag(f.number, 0)
            tail.append(f"parts.append({t} + _v(int({a})))")
        elif f.type == FD.TYPE_STRING and not _repeated(f):
            env[t] = _tag(f.number, 2)
            tail.append(f"_b = {a}.encode(); parts.append({t} + _v(len(_b)) + _b)")
        elif f.type == FD.TYPE_MESSAGE and not _repeated(f):
            env[t] = _tag(f.number, 2)
            tail.append(f"parts.append({t} + _v(len({a})) + {a})")
        else:
            raise EncoderShapeError(f"{desc.full_name}.{f.name}: field type {f.type} has no fast encoder")
    env["_pack"] = struct.Struct(fmt).pack
    body = [f"    parts = [_pack({', '.join(pack_args)})]" if pack_args else "    parts = []"]
    body += [f"    {line}" for line in tail]
    src = f"def encode({', '.join(args)}):\n" + "\n".join(body) + "\n    return b''.join(parts)\n"
    exec(compile(src, f"<fastpb {desc.full_name}>", "exec"), env)
    fn = env["encode"]
    fn.__doc__ = f"{desc.full_name}: {', '.join(f.name for f in desc.fields)}"
    return fn


def fixed_reader(message_class: type[Message], **lengths: int) -> Callable[[bytes], tuple | None]:
    """A reader of the fixed block `encoder(message_class, **lengths)` writes first: every double of the
    message (repeated ones flattened), in descriptor order, from one struct.unpack_from.

    Returns None when `payload` does not start with that block (another writer, other lengths):
    the caller then parses with the generated class. The other fields are not read here.
    """
    desc = message_class.DESCRIPTOR
    tags_fmt, values_fmt = "<", "<"
    tags: list[bytes] = []
    for f in desc.fields:
        if f.type != FD.TYPE_DOUBLE:
            continue
        if _repeated(f):
            if f.name not in lengths:
                raise EncoderShapeError(f"{desc.full_name}.{f.name}: give its length")
            n = lengths[f.name]
            tag = _tag(f.number, 2) + varint(8 * n)
        else:
            n, tag = 1, _tag(f.number, 1)
        tags.append(tag)
        tags_fmt += f"{len(tag)}s{8 * n}x"  # the tags, the values skipped ...
        values_fmt += f"{len(tag)}x{n}d"  # ... and the values, the tags skipped
    expected = tuple(tags)
    tags_of, values_of = struct.Struct(tags_fmt), struct.Struct(values_fmt)
    size, unpack_tags, unpack_values = values_of.size, tags_of.unpack_from, values_of.unpack_from

    def read(payload: bytes) -> tuple | None:
        if len(payload) < size or unpack_tags(payload) != expected:
            return None
        return unpack_values(payload)

    read.__doc__ = f"the doubles of {desc.full_name}'s fixed block, or None"
    return read
