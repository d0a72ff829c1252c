# AllowedCollisionEntry: One row of an allowed collision matrix.
bool[] enabled
