from ._rewag import City as City
