# One change of a net instance: published on every start, evolution, end and kill.
builtin_interfaces/Time stamp
# started, evolved (a transition fired), ended, killed, queued, refused, error, running (snapshots)
string event
# Instance id; 0 for a request that has no instance (queued, or refused before starting).
int64 instance
string net
string owner
# The instance that started this one; 0: started by the dispatcher or by a run request.
int64 parent
# Names of the marked places after the change (binary nets: a set).
string[] marking
# The transition that fired (evolved only).
string transition
# What made it fire: "message:<event>", "timeout:<timer>", "ended:<net>" or "immediate".
string cause
# Why it was refused / what went wrong / why it was killed.
string detail
# Version of the bundle the instance runs on (instances keep the one they started with).
string bundle_version
