# ObjectType: Key of an object type in a database.
string key
string db
