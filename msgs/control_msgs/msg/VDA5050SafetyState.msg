# VDA5050SafetyState: Safety state in the VDA 5050 sense.
string e_stop
bool field_violation
string AUTO_ACK="autoAck"
string MANUAL="manual"
string REMOTE="remote"
string NONE="none"
