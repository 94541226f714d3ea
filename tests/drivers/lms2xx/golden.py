"""Protocol bytes copied from ../shared/data/lms2xx (not in a user's clone): golden telegrams with
verified CRCs and one real captured 361-value measurement (DTU usick.cpp `sim361`, mm, mode 02)."""

#: (name, wire bytes) of every request in golden-vectors.txt (host -> LMS, address 0x00)
GOLDEN_REQUESTS = {
    "status": "02 00 01 00 31 15 12",
    "errors": "02 00 01 00 32 16 12",
    "type": "02 00 01 00 3A 1E 12",
    "read_config": "02 00 01 00 74 50 12",
    "reset": "02 00 01 00 10 34 12",
    "one_scan": "02 00 02 00 30 01 31 18",
    "start_stream": "02 00 02 00 20 24 34 08",
    "stop_stream": "02 00 02 00 20 25 35 08",
    "baud_38400": "02 00 02 00 20 40 50 08",
    "baud_19200": "02 00 02 00 20 41 51 08",
    "baud_9600": "02 00 02 00 20 42 52 08",
    "baud_500000": "02 00 02 00 20 48 58 08",
    "install": "02 00 0A 00 20 00 53 49 43 4B 5F 4C 4D 53 BE C5",
    "variant_180_1": "02 00 05 00 3B B4 00 64 00 97 49",
    "variant_180_05": "02 00 05 00 3B B4 00 32 00 3B 1F",
    "variant_100_025": "02 00 05 00 3B 64 00 19 00 E7 72",
    "variant_100_1": "02 00 05 00 3B 64 00 64 00 1D 0F",
    "variant_100_05": "02 00 05 00 3B 64 00 32 00 B1 59",
    "field_a_45": "02 00 03 00 45 01 00 A6 D2",
    "active_field_41": "02 00 02 00 41 00 D2 69",
}

#: every reply in golden-vectors.txt (LMS -> host)
GOLDEN_REPLIES = {
    "ack_mode_ok": "06 02 80 03 00 A0 00 10 16 0A",
    "mode_ok_addr81": "02 81 03 00 A0 00 10 36 1A",
    "power_on": "02 81 17 00 90 4C 4D 53 32 30 30 3B 33 30 31 30 36 33 3B 56 30 32 2E 30 36 20 13 64 5A",
    "wrong_password": "02 80 03 00 A0 01 10 14 0B",
    "variant_180_05_ok": "02 80 07 00 BB 01 B4 00 32 00 10 03 9D",
    "reset_ack": "02 80 02 00 91 10 79 30",
    "b0_5_values_cm": "02 80 0E 00 B0 05 00 64 00 C8 00 FF 1F FE 1F F7 1F 10 FC EA",
}

#: a copy seen in the wild with a wrong CRC (the correct one is 58 08)
KNOWN_BAD_500K = "02 00 02 00 20 48 50 08"

#: 732 bytes: 02 80 D6 02 B0 69 41 ... 10 64 47 (CRC 0x4764)
CAPTURED_B0_361_MM = bytes.fromhex(
    "02 80 d6 02 b0 69 41 cb 08 cb 08 c2 08 c2 08 c3 08 ba 08 b9 08 b0 08 9e "
    "08 89 08 62 08 44 08 21 08 13 08 f8 07 e9 07 e9 07 e2 07 e7 07 e8 07 e5 "
    "07 f0 07 e8 07 e8 07 ea 07 e3 07 e3 07 e5 07 d0 07 c2 07 b8 07 c3 07 44 "
    "07 32 07 20 07 1f 07 17 07 01 07 2b 07 55 07 5f 07 57 07 43 07 58 07 15 "
    "08 b8 08 c2 08 ab 08 44 08 ed 07 a7 07 5e 07 1c 07 d4 06 86 06 82 06 cb "
    "06 11 09 1b 09 24 09 2d 09 36 09 36 09 3f 09 3f 09 d5 08 34 08 f3 07 07 "
    "08 05 08 15 08 1d 08 1a 08 2b 08 15 08 16 08 15 08 09 08 fb 07 d8 07 02 "
    "08 ec 07 c7 07 7f 07 90 07 a1 12 75 12 37 10 20 0f e9 0e a5 0e 65 0e 30 "
    "0e fc 0d cb 0d 9b 0d 72 0d 3e 0d 11 0d e0 0c b3 0c 93 0c 67 0c 42 0c 25 "
    "0c 3d 0c 3e 0c 06 0c ec 0b d9 0b f6 0b f2 0b 0a 0c 17 0c 32 0c 43 0c 5e "
    "0c 79 0c 6d 0c 51 0c 3c 0c 30 0c 31 0c 3f 0c 75 0c cc 0c 0f 0d 1c 0d 89 "
    "0d d6 0d 0a 0c c6 0b c9 0d d3 0d cf 0d be 0d a3 0d 93 0d 87 0d 10 0d 6e "
    "0d 92 0d a5 0d ac 0d ac 0d a9 0d 73 0d 6c 0d 60 0d 63 0d 5c 0d 4d 0d 45 "
    "0d 36 0d 1c 0d 13 0d d6 0c d5 0c 18 0d 1c 0d 16 0d 1c 0d f1 0c e9 0c e2 "
    "0c dc 0c e5 0c d2 0c cd 0c e6 0c d2 0c d8 0c d0 0c db 0c d7 0c e1 0c d5 "
    "0c d7 0c dc 0c db 0c d9 0c e4 0c e4 0c e6 0c e2 0c e8 0c e8 0c ec 0c fb "
    "0c ed 0c f1 0c f6 0c fd 0c 03 0d 07 0d 0a 0d 1d 0d 1e 0d 27 0d 36 0d 44 "
    "0d 3c 0d 37 0d 41 0d 4a 0d 54 0d 62 0d 5b 0d 62 0d 77 0d 76 0a 71 0a 83 "
    "0a 82 0a 81 0a 80 0a 81 0a 82 0a 72 0a 92 0a 98 0d b1 0c bc 0c 26 0c 89 "
    "0b 20 0b 3d 0b a8 0b af 0b b4 0b c0 0b c6 0b d0 0b da 0b e2 0b e8 0b ed "
    "0b f8 0b 0a 0c 03 0c 0f 0c 35 0c 41 0c 39 0c 28 0c f2 0b b7 0b 5a 0e cf "
    "0d 92 0b b9 08 45 08 43 08 ab 08 26 0b 4f 0b 83 0b 30 0c 7f 0d 37 11 68 "
    "0f 70 0b 41 0b 7a 22 65 22 63 22 58 22 49 22 43 22 3e 22 33 22 2c 22 25 "
    "22 1d 22 15 22 15 22 18 22 07 22 05 22 00 22 ff 21 fd 21 f8 21 f1 21 e3 "
    "21 e0 21 d9 21 d2 21 d7 21 cb 21 d0 21 da 21 cf 21 cf 21 d0 21 cb 21 ca "
    "21 c2 21 c2 21 b9 21 b9 21 b4 21 b0 21 af 21 9e 21 97 21 98 21 a4 21 a1 "
    "21 9c 21 c2 21 c3 21 bf 21 bf 21 c1 21 b4 21 b8 21 bf 21 c3 21 bd 21 c8 "
    "21 ca 21 c0 21 d0 21 d1 21 c5 21 ca 21 d1 21 f0 21 32 22 2f 22 2b 22 2f "
    "22 2a 22 2f 22 2f 22 4f 22 5d 22 5e 22 70 22 86 22 b5 22 cc 22 1c 23 3c "
    "05 48 05 d4 21 2f 23 fe 22 c0 22 2b 23 3c 05 3a 05 33 05 33 05 28 05 1e "
    "05 1b 23 b1 22 d7 22 18 05 10 64 47 "
)
