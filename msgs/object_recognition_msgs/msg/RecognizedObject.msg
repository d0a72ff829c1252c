# RecognizedObject: One recognised object with its pose and geometry.
std_msgs/Header header
object_recognition_msgs/ObjectType type
float32 confidence
sensor_msgs/PointCloud2[] point_clouds
shape_msgs/Mesh bounding_mesh
geometry_msgs/Point[] bounding_contours
geometry_msgs/PoseWithCovarianceStamped pose
