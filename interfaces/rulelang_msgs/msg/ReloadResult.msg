# The answer to a ReloadRequest.
builtin_interfaces/Time stamp
string request_id
# true: the new bundle is active for new instances; false: refused, the old one stays active.
bool accepted
# The bundle version active after the request.
string bundle_version
string previous_version
# Why the bundle was refused (one line per problem).
string[] errors
