# Every running instance, for monitors that join late: published on change and periodically.
builtin_interfaces/Time stamp
# Version of the bundle new instances start from.
string bundle_version
# One entry per running instance; `event` is "running".
NetStatus[] instances
# The engine's counters as JSON: messages heard, malformed or incomplete ones (refused and
# counted, never acted on), firings, run errors, ...
string stats_json
