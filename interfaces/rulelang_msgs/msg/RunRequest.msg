# Ask the dispatcher to run a net (RoboGraph's "PN execution" message).
# Name of the net, as in the bundle's manifest.
string net
# Who asks. Owner and priority decide who may kill the instance later (paper, section 4.2).
string owner
int32 priority
# serial: wait until the owner's previous run of this net ends; parallel (or empty): start now.
string mode
# Start data of the run: a JSON object {input name: value}; empty means {}.
string args_json
