# Local-navigator command: switch to the left lane or return right.
# left, right
string direction
# How far the manoeuvre may go (the overtaking-allowed distance), metres.
float64 max_distance
