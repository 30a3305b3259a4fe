"""
ROS 2 parameter files read as rcl reads them, free of ROS.

rcl_yaml_param_parser types each value itself, not by YAML 1.1 as PyYAML does:
`1e-9` is a double to rcl and a string to PyYAML, `y` a boolean to rcl, and
`2024-13-01` a date PyYAML fails to build.  Reading a parameter file with PyYAML alone
would so refuse values the nodes take, or the reverse; everything here that reads a
parameter file (the `risley` command, the nodes' start-up checks, the launcher) reads
it with `load_rcl_yaml`.
"""

from __future__ import annotations

import math
import re
import sys
from typing import Any

import yaml

__all__ = ['every_node', 'load_rcl_yaml', 'node_matches', 'rcl_scalar']

# rcl_yaml_param_parser (get_value) types every scalar that is neither quoted nor tagged
# !!str itself: these words are booleans; text that strtoll (base 0) reads whole is an
# integer; text that strtod reads whole without overflow or underflow a double; all
# else a string.  PyYAML's YAML 1.1 rules differ: 1e-9, 1.0e9 and nan are strings there,
# 'y' too, 1_000 and 1:30 integers, and 2024-13-01 a date that fails to build.
_RCL_TRUE = frozenset('Y y yes Yes YES true True TRUE on On ON'.split())
_RCL_FALSE = frozenset('N n no No NO false False FALSE off Off OFF'.split())
_RCL_SPECIAL = {
    '.nan': math.nan,
    '.NaN': math.nan,
    '.NAN': math.nan,
    **{
        f'{sign}.{word}': -math.inf if sign == '-' else math.inf
        for sign in ('', '+', '-')
        for word in ('inf', 'Inf', 'INF')
    },
}
_RCL_INT = re.compile(r'[-+]?(?:0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)')
_RCL_DECIMAL = re.compile(r'[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?')
_RCL_HEX = re.compile(
    r'[-+]?0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][-+]?[0-9]+)?'
)
_RCL_WORD = re.compile(r'[-+]?(?:inf|infinity|nan(?:\([0-9A-Za-z_]*\))?)', re.IGNORECASE)
_UNTAGGED = 'tag:risley,2025:untagged'
_STR = 'tag:yaml.org,2002:str'


def rcl_scalar(text: str) -> bool | int | float | str:
    """Read a plain (unquoted, untagged) YAML scalar as rcl reads a parameter value."""
    if text in _RCL_TRUE or text in _RCL_FALSE:
        return text in _RCL_TRUE
    if _RCL_INT.fullmatch(text):
        digits = text.lstrip('+-')
        base = (
            16
            if digits[:2] in ('0x', '0X')
            else 8
            if digits[:1] == '0' and len(digits) > 1
            else 10
        )
        integer = int(digits, base) * (-1 if text[0] == '-' else 1)
        if -(2**63) <= integer < 2**63:
            return integer  # else strtoll overflows and rcl reads a double
    if text in _RCL_SPECIAL:
        return _RCL_SPECIAL[text]
    if _RCL_WORD.fullmatch(text):
        return float(text.split('(')[0])  # nan(chars): a NaN
    hexadecimal = _RCL_HEX.fullmatch(text) is not None
    if not hexadecimal and not _RCL_DECIMAL.fullmatch(text):
        return text
    try:
        value = float.fromhex(text) if hexadecimal else float(text)
    except OverflowError:
        return text
    mantissa = re.split(
        '[pP]' if hexadecimal else '[eE]', text.lstrip('+-')[2 if hexadecimal else 0:]
    )[0]
    if math.isinf(value) or (abs(value) < sys.float_info.min and mantissa.strip('0.')):
        return text  # strtod's ERANGE: rcl reads a string
    return value


class _RclComposer(yaml.SafeLoader):
    """Composes YAML nodes, leaving scalars that are neither quoted nor tagged untyped."""

    def resolve(self, kind, value, implicit):
        if kind is yaml.ScalarNode and implicit[0]:
            return _UNTAGGED
        return super().resolve(kind, value, implicit)


def load_rcl_yaml(text: str) -> Any:
    """
    Load the YAML document `text` with its values typed as rcl types parameter values.

    Plain scalars are typed by `rcl_scalar`; quoted and !!str scalars are strings,
    mapping keys their text.  Raises yaml.YAMLError for text that is not YAML.
    """
    loader = _RclComposer(text)
    try:
        node = loader.get_single_node()
        return None if node is None else _rcl_node(node, ())
    except RecursionError:
        raise yaml.YAMLError('nested too deeply') from None
    finally:
        loader.dispose()


def _rcl_node(node: yaml.Node, parents: tuple) -> Any:
    if isinstance(node, yaml.ScalarNode):
        if node.tag == _STR or node.style in ("'", '"'):
            return node.value
        return rcl_scalar(node.value)
    if any(node is parent for parent in parents):
        raise yaml.YAMLError('an alias refers to a node that contains it')
    parents = (*parents, node)
    if isinstance(node, yaml.SequenceNode):
        return [_rcl_node(item, parents) for item in node.value]
    out = {}
    for key, value in node.value:
        if not isinstance(key, yaml.ScalarNode):
            raise yaml.YAMLError(f'a mapping key must be a name, not {key.id} ({key.start_mark})')
        out[key.value] = _rcl_node(value, parents)
    return out


def node_matches(pattern: str, fqn: str) -> bool:
    """
    Tell whether a parameter-file section or a `-p NODE:` prefix applies to node `fqn`.

    By rcl's rule: a node name or a fully qualified one, `*` for one name token and `**` for
    any number (so `/**/tracker` is the tracker in any namespace).
    """
    if not pattern.startswith('/'):  # rcl reads "sim" as "/sim"
        pattern = '/' + pattern
    regex = ''.join(
        '(/[^/]+)*' if tok == '**' else '/' + '[^/]*'.join(re.escape(p) for p in tok.split('*'))
        for tok in pattern.split('/')[1:]
    )
    return re.fullmatch(regex, fqn) is not None


def every_node(pattern: str) -> bool:
    """
    Tell whether a parameter-file section applies to every node, whatever its name and namespace.

    `/**` and `/**/*` (and the like: `*` and `**` tokens only, at least one `**`, at most one
    `*`), as `node_matches` reads them.
    """
    tokens = pattern.lstrip('/').split('/')
    return (set(tokens) <= {'*', '**'} and '**' in tokens and tokens.count('*') <= 1)
