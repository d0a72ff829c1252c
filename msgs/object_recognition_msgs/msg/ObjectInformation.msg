# ObjectInformation: Name and reference geometry of an object type.
string name
shape_msgs/Mesh ground_truth_mesh
sensor_msgs/PointCloud2 ground_truth_point_cloud
