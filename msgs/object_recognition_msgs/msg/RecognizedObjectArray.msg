# RecognizedObjectArray: Recognised objects of one scene.
std_msgs/Header header
object_recognition_msgs/RecognizedObject[] objects
float32[] cooccurrence
