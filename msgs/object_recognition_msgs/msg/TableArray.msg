# TableArray: Several table tops.
std_msgs/Header header
object_recognition_msgs/Table[] tables
