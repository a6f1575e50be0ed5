# Something the dispatcher received and dropped: a malformed message, an unknown net, ...
builtin_interfaces/Time stamp
# The topic it came on.
string topic
string reason
