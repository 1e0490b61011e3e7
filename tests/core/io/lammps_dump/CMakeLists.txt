shardmesh_test(io_lammps_dump_test SOURCES lammps_dump_test.cpp LIBS shardmesh_io TIMEOUT 60)
