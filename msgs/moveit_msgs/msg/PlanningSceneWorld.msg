# PlanningSceneWorld: The world part of a planning scene.
CollisionObject[] collision_objects
octomap_msgs/OctomapWithPose octomap
