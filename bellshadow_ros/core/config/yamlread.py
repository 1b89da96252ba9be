"""Reading a YAML file that no input can hurt: every failure is one short ConfigError line.

:func:`read_yaml` reads a regular file of at most :data:`.limits.MAX_CONFIG_BYTES` bytes of
strict UTF-8 (never a device, a pipe or a directory), then checks the YAML events before
building anything: no aliases (``*name``: a few hundred bytes of them expand to gigabytes),
nesting at most :data:`.limits.MAX_YAML_DEPTH` deep, at most :data:`.limits.MAX_YAML_NODES`
values. Building the values refuses keys that are not strings, numbers longer than
:data:`.limits.MAX_NUMBER_CHARS` characters and values YAML's own constructors choke on
(``!!timestamp 2026-02-30``), each naming the line, and a key given twice in one mapping
(YAML keeps the last one, silently), naming the key and both lines.
"""

from __future__ import annotations

import yaml

from ..earth.orbits import read_text_file
from ..fields import clip, echo
from .errors import MAX_KEY_TEXT, ConfigError, key_text, shown_path
from .limits import MAX_CONFIG_BYTES, MAX_NUMBER_CHARS, MAX_YAML_DEPTH, MAX_YAML_NODES

#: libyaml's parser when PyYAML has it (ten times faster), else PyYAML's own.
_BaseLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _line(mark) -> str:
    return f"line {mark.line + 1}" if mark is not None else "unknown line"


class _Loader(_BaseLoader):
    """YAML's safe loader, refusing non-string keys and overlong numbers, naming the line."""

    where = "config"

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep)
        except (ConfigError, yaml.YAMLError):
            raise
        except Exception:  # PyYAML's constructors raise anything on bad input
            tag = str(node.tag).replace("tag:yaml.org,2002:", "!!")
            value = f" {echo(node.value, 40)}" if isinstance(node.value, str) else ""
            raise ConfigError(f"{self.where}: not valid YAML: not a {clip(tag, 40)}{value} "
                              f"({_line(node.start_mark)})") from None

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                if not isinstance(key, str):
                    raise ConfigError(f"{self.where}: key {echo(key, 60)}: keys must be strings "
                                      f"({_line(key_node.start_mark)})")
        return super().construct_mapping(node, deep)

    def _number(self, node, construct):
        if isinstance(node, yaml.ScalarNode) and len(node.value) > MAX_NUMBER_CHARS:
            raise ConfigError(f"{self.where}: a number of {len(node.value)} characters "
                              f"({_line(node.start_mark)}): at most {MAX_NUMBER_CHARS}")
        return construct(self, node)

    def construct_yaml_int(self, node):
        return self._number(node, _BaseLoader.construct_yaml_int)

    def construct_yaml_float(self, node):
        return self._number(node, _BaseLoader.construct_yaml_float)


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)
_Loader.add_constructor("tag:yaml.org,2002:float", _Loader.construct_yaml_float)


def _check_events(text: str, where: str) -> None:
    """Refuse aliases, deep nesting and too many values, from the parser's events alone."""
    depth = nodes = 0
    for event in yaml.parse(text, Loader=_BaseLoader):
        if isinstance(event, yaml.AliasEvent):
            raise ConfigError(f"{where}: YAML aliases are not allowed "
                              f"({_line(event.start_mark)})")
        if isinstance(event, (yaml.ScalarEvent, yaml.CollectionStartEvent)):
            nodes += 1
            if nodes > MAX_YAML_NODES:
                raise ConfigError(f"{where}: more than {MAX_YAML_NODES} values "
                                  f"({_line(event.start_mark)})")
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise ConfigError(f"{where}: nested deeper than {MAX_YAML_DEPTH} levels "
                                  f"({_line(event.start_mark)})")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def _yaml_error(e: yaml.YAMLError, text: str, where: str) -> ConfigError:
    if isinstance(e, yaml.reader.ReaderError):
        char = e.character if isinstance(e.character, int) else ord(e.character)
        line = text.count("\n", 0, e.position) + 1
        return ConfigError(f"{where}:{line}: not valid YAML: unacceptable character "
                           f"#x{char:04x} ({e.reason})")
    mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
    line = f":{mark.line + 1}" if mark is not None else ""
    problem = getattr(e, "problem", None) or getattr(e, "context", None) or str(e)
    return ConfigError(f"{where}{line}: not valid YAML: {clip(' '.join(problem.split()), 120)}")


def _key_path(path: str, key) -> str:
    return clip(f"{path}.{key_text(key)}" if path else key_text(key), MAX_KEY_TEXT)


def _check_duplicate_keys(node, where: str, path: str = "") -> None:
    """Refuse a mapping that holds a key twice (YAML's last one would win, silently), naming
    the key and both lines; ``path`` is the dotted key of ``node``."""
    if isinstance(node, yaml.MappingNode):
        seen = {}
        for key_node, value_node in node.value:
            if isinstance(key_node, yaml.ScalarNode) and key_node.tag != "tag:yaml.org,2002:merge":
                key = key_node.value
                if (key_node.tag, key) in seen:
                    first = seen[(key_node.tag, key)].line + 1
                    raise ConfigError(
                        f"{where}:{key_node.start_mark.line + 1}: {_key_path(path, key)}: "
                        f"duplicate key (first at {where}:{first}; YAML would keep the last "
                        "silently)")
                seen[(key_node.tag, key)] = key_node.start_mark
                _check_duplicate_keys(value_node, where, _key_path(path, key))
            else:
                _check_duplicate_keys(value_node, where, path)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _check_duplicate_keys(item, where, clip(f"{path}[{i}]", MAX_KEY_TEXT))


def parse_yaml(text: str, where: str):
    """The value of one YAML document (``text``); errors start with ``where``. A key given
    twice in one mapping is refused, naming both lines."""
    try:
        _check_events(text, where)
        loader = _Loader(text)
        loader.where = where
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            _check_duplicate_keys(node, where)
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except yaml.YAMLError as e:
        raise _yaml_error(e, text, where) from None


def read_yaml(path: str):
    """Parse a YAML file; errors name the file and the line."""
    text = read_text_file(path, MAX_CONFIG_BYTES, ConfigError)
    return parse_yaml(text, shown_path(path))
