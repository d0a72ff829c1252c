"""MoveIt move_group interfaces over the request pipeline: one file per interface group."""
