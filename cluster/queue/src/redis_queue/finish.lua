-- Publishes a finished job to the stream of the gateway that asked, if the
-- lease is still this worker's: a job whose lease ran out was requeued, and
-- only its new holder may deliver it, so no result arrives twice.
-- ARGV: prefix, lease, stream, stream lifetime ms, head, chunk...
local P, lease, stream = ARGV[1], ARGV[2], ARGV[3]
if redis.call('ZREM', P .. 'inflight', lease) == 0 then return 0 end
redis.call('HDEL', P .. 'held', lease)
redis.call('HDEL', P .. 'heldprio', lease)
redis.call('HDEL', P .. 'holder', lease)
redis.call('HDEL', P .. 'leasedgen', lease)
local id = string.match(lease, '^(%d+:%d+):')
if redis.call('HGET', P .. 'leased', id) == lease then redis.call('HDEL', P .. 'leased', id) end
redis.call('HDEL', P .. 'attempts', id)
redis.call('HDEL', P .. 'failed', lease)
redis.call('XADD', stream, '*', 'lease', lease, 'chunks', #ARGV - 5, 'head', ARGV[5])
for i = 6, #ARGV do
  redis.call('XADD', stream, '*', 'lease', lease, 'chunk', ARGV[i])
end
redis.call('PEXPIRE', stream, ARGV[4])
return 1
